"""Markdown summary of demo runs, from their ``metrics.json`` (what the README's results
table is made of): ``python -m sims.report [--bench BENCH.json] runs/walk runs/stand ...``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

COLUMNS = [
    ("run", lambda d, m: d.name),
    ("robot", lambda d, m: m.get("robot")),
    ("behaviour", lambda d, m: m.get("behaviour")),
    ("sim [s]", lambda d, m: f"{m['duration_s']:.1f}"),
    ("fell", lambda d, m: "yes" if m.get("fell") else "no"),
    ("steps", lambda d, m: m.get("steps", "")),
    ("distance [m]", lambda d, m: f"{m['distance_m']:.2f}" if "distance_m" in m else ""),
    ("yaw [°]", lambda d, m: f"{m['yaw_change_deg']:.1f}" if "yaw_change_deg" in m else ""),
    ("max slip [mm]", lambda d, m: f"{1000 * m['max_foot_slip_m']:.1f}"),
    ("max friction use", lambda d, m: f"{m['max_friction_use']:.2f}"),
    ("min normal [N]", lambda d, m: f"{m['min_normal_force_n']:.0f}" if m.get("min_normal_force_n") is not None else ""),
    ("CoM RMS [mm]", lambda d, m: f"{1000 * m['com_error_rms_m']:.1f}"),
    ("ctrl median/p95 [µs]", lambda d, m: f"{m['controller_time_us']['median']:.0f} / {m['controller_time_us']['p95']:.0f}"),
    ("replayed median/p95 [µs]", lambda d, m: f"{m['controller_time_replayed_us']['median']:.0f} / "
                                             f"{m['controller_time_replayed_us']['p95']:.0f}"
                                             if "controller_time_replayed_us" in m else ""),
    ("QP failures", lambda d, m: m.get("qp_failures")),
    ("RTF", lambda d, m: f"{m['real_time_factor']:.2f}" if m.get("real_time_factor") else ""),
]


def _baseline(bench_file) -> float | None:
    """Median µs of the benchmark's case (a) with the ProxSuite QP in ``bench_file``."""
    try:
        return json.loads(Path(bench_file).read_text())["cases"]["double_support"]["qp_proxsuite"]["median_us"]
    except (OSError, KeyError, ValueError):
        return None


def _ratio(m, key) -> str:
    return f"{m[key]:.2f}" if key in m else ""


def table(dirs, bench_file=None) -> str:
    """The markdown table; with ``bench_file`` (a ``python -m wbc.bench --json`` file of the same
    session) a last column gives each run's in-loop controller median over the benchmark's
    case (a) median (ProxSuite QP): the machine's speed drifts, the ratio much less."""
    base = _baseline(bench_file) if bench_file else None
    cols = list(COLUMNS)
    cols.append(("ctrl ÷ case (a), same run", lambda d, m: _ratio(m, "controller_time_ratio_to_case_a")))
    cols.append(("replayed ÷ case (a)", lambda d, m: _ratio(m, "controller_time_replayed_ratio_to_case_a")))
    if base:
        cols.append(("ctrl ÷ bench (a)", lambda d, m: f"{m['controller_time_us']['median'] / base:.2f}"))
    rows = []
    for d in map(Path, dirs):
        f = d / "metrics.json"
        if not f.is_file():
            continue
        m = json.loads(f.read_text())
        rows.append([str(fn(d, m)) for _, fn in cols])
    head = "| " + " | ".join(c for c, _ in cols) + " |"
    sep = "|" + "|".join("---" for _ in cols) + "|"
    lines = [head, sep] + ["| " + " | ".join(r) + " |" for r in rows]
    if base:
        lines.append("")
        lines.append(f"Benchmark case (a), ProxSuite QP, same session: {base:.0f} µs median ({bench_file}).")
    return "\n".join(lines)


if __name__ == "__main__":
    args = sys.argv[1:]
    bench = None
    if "--bench" in args:
        i = args.index("--bench")
        bench = args[i + 1]
        del args[i : i + 2]
    print(table(args, bench))
