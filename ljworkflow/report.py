"""A self-contained HTML report of a job: headings, tables of figures, images and animations
embedded as data URIs (one file to send or open anywhere).

Every text is escaped (``html.escape``): run names, figures and messages never become markup.
"""

from __future__ import annotations

import base64
import html
import math
import os
from pathlib import Path

from .rundir import atomic_write_text

_MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
_STYLE = ("body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
          "table{border-collapse:collapse;margin:.5em 0 1.5em}td,th{border:1px solid #ccc;padding:.25em .6em;"
          "text-align:left;font-variant-numeric:tabular-nums}th{background:#f3f3f3}img{max-width:100%}"
          ".miss{color:#a00}.met{color:#070}figure{margin:1em 0}figcaption{font-size:.9em;color:#555}")


def number(value) -> str:
    """A figure as text: 4 significant digits for floats, as is otherwise."""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.4g}"
    return str(value)


class Report:
    """An HTML document built section by section.

    Parameters
    ----------
    title : str
    """

    def __init__(self, title: str):
        self.title = title
        self._parts: list[str] = [f"<h1>{html.escape(title)}</h1>"]

    def heading(self, text: str) -> None:
        """A section heading."""
        self._parts.append(f"<h2>{html.escape(text)}</h2>")

    def text(self, text: str, css: str | None = None) -> None:
        """A paragraph (``css``: a class of the stylesheet, ``miss`` or ``met``)."""
        cls = f' class="{html.escape(css)}"' if css else ""
        self._parts.append(f"<p{cls}>{html.escape(text)}</p>")

    def table(self, rows, header=None) -> None:
        """A table of ``rows`` (sequences of cells; numbers through :func:`number`).

        Parameters
        ----------
        rows : iterable of sequence
        header : sequence of str, optional
        """
        out = ["<table>"]
        if header:
            out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>")
        for row in rows:
            out.append("<tr>" + "".join(f"<td>{html.escape(number(c))}</td>" for c in row) + "</tr>")
        self._parts.append("".join(out) + "</table>")

    def image(self, path: str | os.PathLike, caption: str) -> bool:
        """Embed the image file ``path`` (PNG, GIF, JPEG) with ``caption``; False (and a note) if it is
        missing, so a report never points at a file that is not there."""
        p = Path(path)
        if not p.is_file() or p.suffix.lower() not in _MIME:
            self.text(f"({caption}: not available)")
            return False
        data = base64.b64encode(p.read_bytes()).decode("ascii")
        self._parts.append(f'<figure><img alt="{html.escape(caption)}" src="data:{_MIME[p.suffix.lower()]};base64,'
                           f'{data}"><figcaption>{html.escape(caption)}</figcaption></figure>')
        return True

    def html(self) -> str:
        """The document."""
        return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(self.title)}</title>'
                f"<style>{_STYLE}</style></head><body>{''.join(self._parts)}</body></html>\n")

    def write(self, path: str | os.PathLike) -> Path:
        """Write the document atomically."""
        return atomic_write_text(path, self.html())
