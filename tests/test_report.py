"""The HTML report: text escaped, images embedded (a missing one said, never linked)."""

import base64

from ljworkflow.report import Report, number


def test_report_escapes_text_and_embeds_images(tmp_path):
    png = tmp_path / "a.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + b"0" * 16)
    rep = Report("run <b>x</b>")
    rep.text("a & <script>alert(1)</script>")
    rep.table([("v", 1.234567, "<i>")], header=("k", "value", "unit"))
    assert rep.image(png, "caption <1>") and not rep.image(tmp_path / "missing.png", "lost")
    out = rep.write(tmp_path / "r.html").read_text()
    assert "<script>" not in out and "&lt;script&gt;" in out and "<b>x</b>" not in out
    assert "<td>1.235</td>" in out and "&lt;i&gt;" in out
    assert f"data:image/png;base64,{base64.b64encode(png.read_bytes()).decode()}" in out
    assert "(lost: not available)" in out and "missing.png" not in out
    assert number(float("nan")) == "nan" and number(3) == "3"
