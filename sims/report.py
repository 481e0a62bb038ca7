"""Markdown summary of demo runs, from their ``metrics.json`` (what the README's results
table is made of): ``python -m sims.report runs/walk runs/stand ...``."""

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
    ("at a joint limit [%] / past it [mrad]", lambda d, m: f"{100 * m['joint_limits']['fraction_at_limit']:.1f} / "
                                                         f"{1000 * m['joint_limits']['max_beyond_rad']:.1f}"
                                                         if "joint_limits" in m else ""),
    ("QP failures", lambda d, m: m.get("qp_failures")),
    ("RTF", lambda d, m: f"{m['real_time_factor']:.2f}" if m.get("real_time_factor") else ""),
]


def _ratio(m, key) -> str:
    return f"{m[key]:.2f}" if key in m else ""


def table(dirs) -> str:
    """The markdown table; the last two columns are each run's controller median (in the loop,
    replayed) over the benchmark's case (a) timed around its loop (``benchmark_case_a_us``):
    the machine's speed drifts, the ratio much less."""
    cols = list(COLUMNS)
    cols.append(("ctrl ÷ case (a), same run", lambda d, m: _ratio(m, "controller_time_ratio_to_case_a")))
    cols.append(("replayed ÷ case (a)", lambda d, m: _ratio(m, "controller_time_replayed_ratio_to_case_a")))
    rows = []
    for d in map(Path, dirs):
        f = d / "metrics.json"
        if not f.is_file():
            continue
        m = json.loads(f.read_text())
        rows.append([str(fn(d, m)) for _, fn in cols])
    head = "| " + " | ".join(c for c, _ in cols) + " |"
    sep = "|" + "|".join("---" for _ in cols) + "|"
    return "\n".join([head, sep] + ["| " + " | ".join(r) + " |" for r in rows])


if __name__ == "__main__":
    print(table(sys.argv[1:]))
