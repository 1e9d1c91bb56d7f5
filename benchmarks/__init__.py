"""Benchmarks: ``python -m benchmarks [--quick] [--only TOPIC ...] [--out PATH]``.

Protocol (COMMON.md): every ``benchmarks/bench_<topic>.py`` defines ``run(quick: bool = False) -> list[dict]``,
each dict ``{"name", "value", "unit", "baseline", "ratio", "note"}``. ``baseline`` is the comparison value
measured side by side in the same run (or ``None``) and ``ratio`` how many times better than the baseline
the measured value is (speed-up: ``baseline_time / time`` or ``rate / baseline_rate``; ``None`` without a
baseline). The runner imports every bench module, runs them one after another, prints one table and writes
``benchmarks/results.json`` atomically with the machine load before and after (the machine may be shared).
A bench that raises is reported as an error row and makes the exit status non-zero; the others still run.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import time
import traceback
from datetime import UTC, datetime
from pathlib import Path

KEYS = ("name", "value", "unit", "baseline", "ratio", "note")
HERE = Path(__file__).resolve().parent

__all__ = ["KEYS", "discover", "format_table", "main", "run_all"]


def discover(directory: str | os.PathLike = HERE) -> list[str]:
    """Topics of the ``bench_<topic>.py`` files in ``directory``, sorted."""
    return sorted(p.stem[len("bench_") :] for p in Path(directory).glob("bench_*.py"))


def _check_row(topic: str, row: dict) -> dict:
    if not isinstance(row, dict):
        raise TypeError(
            f"bench_{topic}.run() must return a list of dicts, got an item of type {type(row).__name__}"
        )
    missing = [k for k in KEYS if k not in row]
    if missing:
        raise ValueError(
            f"bench_{topic}: result {row.get('name', row)!r} lacks keys {missing} (protocol: {KEYS})"
        )
    return {"topic": topic, **{k: row[k] for k in KEYS}}


def run_all(
    quick: bool = False, only: list[str] | None = None, package: str = __name__
) -> tuple[list[dict], bool]:
    """Run the selected bench modules; return (rows, all_ok)."""
    topics = discover()
    if only:
        unknown = sorted(set(only) - set(topics))
        if unknown:
            raise ValueError(f"no benchmark topic(s) {unknown}; available: {topics}")
        topics = [t for t in topics if t in only]
    rows, ok = [], True
    for topic in topics:
        t0 = time.perf_counter()
        try:
            mod = importlib.import_module(f"{package}.bench_{topic}")
            got = mod.run(quick=quick)
            rows.extend(_check_row(topic, r) for r in got)
        except Exception as err:  # report and go on: one broken bench must not hide the others
            ok = False
            rows.append(
                {
                    "topic": topic,
                    "name": "ERROR",
                    "value": None,
                    "unit": "",
                    "baseline": None,
                    "ratio": None,
                    "note": f"{type(err).__name__}: {err}",
                    "traceback": traceback.format_exc(),
                }
            )
        rows.append(
            {
                "topic": topic,
                "name": "(bench wall time)",
                "value": time.perf_counter() - t0,
                "unit": "s",
                "baseline": None,
                "ratio": None,
                "note": "",
            }
        )
    return rows, ok


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        a = abs(v)
        return f"{v:.3g}" if (a >= 1e4 or (a < 1e-2 and a > 0)) else f"{v:.3f}".rstrip("0").rstrip(".")
    return str(v)


def format_table(rows: list[dict]) -> str:
    """A plain-text table of the result rows."""
    head = ("topic", "name", "value", "unit", "baseline", "ratio", "note")
    cells = [head] + [tuple(_fmt(r.get(k)) for k in head) for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(head) - 1)]
    lines = []
    for j, c in enumerate(cells):
        lines.append("  ".join(s.ljust(w) for s, w in zip(c[:-1], widths, strict=True)) + "  " + c[-1])
        if j == 0:
            lines.append("-" * (sum(widths) + 2 * len(widths) + 4))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    parser.add_argument(
        "--only", nargs="+", metavar="TOPIC", help=f"run only these topics ({', '.join(discover())})"
    )
    parser.add_argument(
        "--out", default=str(HERE / "results.json"), help="results file (default benchmarks/results.json)"
    )
    args = parser.parse_args(argv)

    from hlmdp.utils import versions, write_json

    started = datetime.now(UTC).isoformat(timespec="seconds")
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    rows, ok = run_all(quick=args.quick, only=args.only)
    seconds = time.perf_counter() - t0
    load_after = os.getloadavg()
    print(format_table(rows))
    print(
        f"\n{seconds:.1f} s; load average (1, 5, 15 min) before {tuple(round(x, 2) for x in load_before)}, "
        f"after {tuple(round(x, 2) for x in load_after)} on {os.cpu_count()} cores"
    )
    write_json(
        args.out,
        {
            "started": started,
            "quick": args.quick,
            "seconds": seconds,
            "cpu_count": os.cpu_count(),
            "load_before": load_before,
            "load_after": load_after,
            "versions": versions(),
            "results": rows,
        },
    )
    print(f"-> {args.out}")
    return 0 if ok else 1
