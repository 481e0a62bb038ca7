"""Sim-to-sim: each demo of the results table run in both physics engines, side by side.

    python -m sims.sim2sim --out runs/sim2sim                 # every demo, both plants
    python -m sims.sim2sim --out runs/sim2sim --only stand,walk --reuse

Each demo runs as ``python -m sims <demo args> --plant <engine>`` would (the same behaviour,
gains and controller; only the plant differs) into ``<out>/<demo>_<engine>/``, one at a time;
then the table is printed (and written to ``<out>/sim2sim.md``): per demo and engine, whether it
fell, the feet's largest slip, the largest friction use, the CoM's RMS error, the normal-force
tracking error (controller's prediction against the plant's measurement, median and max, and
the window's hand force RMS error), the behaviour's own outcome, the controller's and the
plant's time per control step and the real-time factor. ``--reuse`` keeps runs whose
``metrics.json`` exists.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

#: (name, CLI arguments): the README results table's demos (``make results``) and the ladder
DEMOS = [
    ("stand", "stand --robot talos --duration 7 --push torso_2_link:150,0,0:0.1:1.0 --push torso_2_link:0,150,0:0.1:4.0"),
    ("walk", "walk --robot talos --steps 10 --step-length 0.2"),
    ("walk_turn", "walk --robot talos --steps 8 --step-length 0.1 --turn 90"),
    ("walk_g1", "walk --robot g1 --steps 10"),
    ("jump", "jump --robot talos --height 0.05"),
    ("window", "window --robot talos --force 20"),
    ("ladder", "ladder --robot talos --rungs 4"),
]
ENGINES = ("pybullet", "mujoco")


def _outcome(m: dict) -> str:
    """The behaviour's own result in a few characters."""
    b = m.get("behaviour")
    if b == "walk" or b == "window" and "steps" in m:
        s = f"{m.get('steps', 0)} steps, {m.get('distance_m', 0.0):.2f} m"
        if abs(m.get("yaw_change_deg", 0.0)) > 1.0:
            s += f", {m['yaw_change_deg']:.0f}°"
        if b == "window":
            s += (f"; hand {m.get('normal_force_mean_n', float('nan')):.1f} N, "
                  f"{100 * m.get('normal_force_within_25pct', 0.0):.0f} % within ±25 %")
            if m.get("normal_force_within_25pct_10ms") is not None:
                s += f" ({100 * m['normal_force_within_25pct_10ms']:.0f} % of 10 ms means)"
        return s
    if b == "jump":
        apex = m.get("apex_height_m")
        return f"apex {1000 * apex:.0f} mm, {'landed' if m.get('landed') else 'not landed'}" if apex is not None else ""
    if b == "stand":
        return f"CoM excursion {1000 * m.get('com_max_excursion_m', 0.0):.0f} mm"
    if b == "ladder":
        return f"{m.get('rungs_climbed', 0)} / {m.get('rungs_planned', 0)} rungs"
    return ""


COLUMNS = [
    ("fell", lambda m: "yes" if m.get("fell") else "no"),
    ("max slip [mm]", lambda m: f"{1000 * m['max_foot_slip_m']:.2f}"),
    ("max friction use", lambda m: f"{m['max_friction_use']:.2f}"),
    ("CoM RMS [mm]", lambda m: f"{1000 * m['com_error_rms_m']:.1f}"),
    ("normal force error median / max [%]",
     lambda m: (f"{100 * m['normal_force_prediction_error']['median']:.2f} / "
                f"{100 * m['normal_force_prediction_error']['max']:.0f}")
     if m.get("normal_force_prediction_error", {}).get("median") is not None else ""),
    ("outcome", _outcome),
    ("ctrl median [µs]", lambda m: f"{m['controller_time_us']['median']:.0f}"),
    ("plant step [µs]", lambda m: f"{m['loop_time_us']['plant_step']:.0f}" if "loop_time_us" in m else ""),
    ("RTF", lambda m: f"{m['real_time_factor']:.2f}" if m.get("real_time_factor") else ""),
]


def table(out: Path, demos=None, engines=ENGINES) -> str:
    """The markdown table of the runs found in ``out`` (missing runs are left out)."""
    head = "| demo | plant | " + " | ".join(c for c, _ in COLUMNS) + " |"
    rows = [head, "|" + "|".join("---" for _ in range(len(COLUMNS) + 2)) + "|"]
    for name, _ in DEMOS:
        if demos is not None and name not in demos:
            continue
        for engine in engines:
            f = Path(out) / f"{name}_{engine}" / "metrics.json"
            if not f.is_file():
                continue
            m = json.loads(f.read_text())
            rows.append(f"| {name} | {engine} | " + " | ".join(str(fn(m)) for _, fn in COLUMNS) + " |")
    return "\n".join(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m sims.sim2sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("runs/sim2sim"))
    p.add_argument("--only", default=None, help="comma-separated demos: " + ",".join(n for n, _ in DEMOS))
    p.add_argument("--plants", default=",".join(ENGINES), help="comma-separated engines (default: both)")
    p.add_argument("--reuse", action="store_true", help="keep the runs that already have a metrics.json")
    p.add_argument("--table-only", action="store_true", help="print the table of the runs in --out, run nothing")
    args = p.parse_args(argv)
    names = [n for n, _ in DEMOS]
    demos = names if args.only is None else [d.strip() for d in args.only.split(",") if d.strip()]
    engines = [e.strip() for e in args.plants.split(",") if e.strip()]
    bad = [d for d in demos if d not in names] + [e for e in engines if e not in ENGINES]
    if bad:
        print(f"error: unknown demo or plant {bad}; demos: {names}, plants: {list(ENGINES)}", file=sys.stderr)
        return 2
    if not args.table_only:
        from .cli import main as sims_main

        for name, cli in DEMOS:
            if name not in demos:
                continue
            for engine in engines:
                run_dir = args.out / f"{name}_{engine}"
                if args.reuse and (run_dir / "metrics.json").is_file():
                    continue
                argv_run = cli.split() + ["--plant", engine, "--out", str(run_dir), "--quiet", "--no-baseline",
                                          "--no-replay-timing"]
                print(f"[sim2sim] {name} in {engine}: python -m sims {' '.join(argv_run)}", file=sys.stderr, flush=True)
                t0 = time.perf_counter()
                with open(args.out.mkdir(parents=True, exist_ok=True) or args.out / f"{name}_{engine}.summary.json", "w") as fh:
                    stdout, sys.stdout = sys.stdout, fh
                    try:
                        rc = sims_main(argv_run)
                    finally:
                        sys.stdout = stdout
                print(f"[sim2sim] {name} in {engine}: exit {rc}, {time.perf_counter() - t0:.0f} s wall", file=sys.stderr,
                      flush=True)
    text = table(args.out, demos, engines)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sim2sim.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
