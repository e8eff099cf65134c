"""Benchmarks: each module ``benchmarks/<name>.py`` has ``main()`` and writes CSV + PNG into
``benchmarks/results/`` with :func:`meta` (machine, date, versions) beside the numbers.
Run all with ``make bench`` (``python -m benchmarks``) or one with ``python -m benchmarks.<name>``;
``python -m benchmarks.<name> --chart`` redraws its PNG from the committed CSV without measuring.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def meta() -> dict:
    """Machine, date and software versions of a benchmark run."""
    from ljworkflow.rundir import now, software_versions

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"date": now(), "host": platform.node(), "cpu": cpu, "cores": available_cores(),
            "machine": platform.machine(), "versions": software_versions()}


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, e.g. a SLURM or taskset allocation), else the
    machine's count.  What a benchmark itself uses (threads, MPI ranks) goes in its own info keys."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def command_line(doc: str, argv: list[str] | None = None, *options: tuple[str, dict]) -> argparse.Namespace:
    """A benchmark's command line: ``options`` as (flag, ``add_argument`` keywords) pairs, and
    ``--chart``: redraw the PNG from the committed CSV, no measurement."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    for flag, kwargs in options:
        ap.add_argument(flag, **kwargs)
    ap.add_argument("--chart", action="store_true", help="redraw the PNG from the committed CSV, no measurement")
    return ap.parse_args(argv)


def subplots(*args, **kwargs):
    """``plt.subplots`` on the Agg backend: benchmarks draw without a display."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kwargs)


def save_figure(fig, name: str, measured: str | None = None) -> None:
    """Stamp ``fig`` with the machine and date of ``results/<name>.meta.json``, lay it out, write
    ``results/<name>.png`` and close it.

    The stamp comes from the meta.json, not :func:`meta`, so a redraw (``--chart``) keeps the date
    of the run that measured the CSV (``measured``: the meta.json of another name, for a second
    chart of one run).  Written atomically: a reader never sees half a PNG, and an interrupted
    redraw keeps the old one.
    """
    import io

    import matplotlib.pyplot as plt

    from ljworkflow.rundir import atomic_write_bytes

    info = read_meta(measured or name)  # a second chart of one run: that run's stamp
    fig.text(0.01, 0.01, f"{info['host']} {info['date'][:10]} {info['cpu'][:40]} {info['cores']} cores", fontsize=6)
    fig.tight_layout()
    buf = io.BytesIO()
    try:
        fig.savefig(buf, dpi=120, format="png")
    finally:
        plt.close(fig)
    atomic_write_bytes(RESULTS / f"{name}.png", buf.getvalue())


def write_csv(name: str, rows: list[dict], info: dict | None = None) -> Path:
    """``results/<name>.csv`` from dict rows, and ``results/<name>.meta.json`` beside it.

    ``info`` adds the run's own keys to :func:`meta`; it may not replace a machine key (``cores``,
    ``host``, ...): the chart stamp reads them, so what the run used needs a key of its own
    (e.g. ``threads``).
    """
    from ljworkflow.rundir import atomic_write_json, atomic_write_text

    machine = meta()
    clash = sorted(set(machine) & set(info or {}))
    if clash:
        raise ValueError(f"info keys {clash} would replace the machine's meta; name what the run used "
                         "differently (e.g. threads, ntasks)")
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.csv"
    keys = list(dict.fromkeys(k for r in rows for k in r))
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())
    atomic_write_json(RESULTS / f"{name}.meta.json", {**machine, **(info or {})})
    return path


def read_csv(name: str) -> list[dict]:
    """Rows of ``results/<name>.csv``, each column typed as a whole (empty cells -> None).

    A column whose filled cells are all ``True``/``False`` gives booleans, one whose cells all
    parse as numbers gives floats, any other stays strings in every row: a list column
    (``per_layer`` "9364" / "5102 576") or a sentinel ("max" among edges) never comes back
    as a float in some rows and a string in others.
    """

    def number(v):
        try:
            float(v)
        except ValueError:
            return False
        return True

    with open(RESULTS / f"{name}.csv") as f:
        rows = list(csv.DictReader(f))
    convert = {}
    for k in dict.fromkeys(k for r in rows for k in r):
        filled = [r[k] for r in rows if r.get(k) not in ("", None)]
        if filled and all(v in ("True", "False") for v in filled):
            convert[k] = lambda v: v == "True"
        elif all(number(v) for v in filled):
            convert[k] = float
        else:
            convert[k] = str
    return [{k: None if v in ("", None) else convert[k](v) for k, v in r.items()} for r in rows]


def read_meta(name: str) -> dict:
    return json.loads((RESULTS / f"{name}.meta.json").read_text())
