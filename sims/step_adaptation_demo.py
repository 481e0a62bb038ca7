"""Single pushes in single support, with and without the walk's DCM step adaptation.

``python -m sims.step_adaptation_demo --out DIR [--impulses 15,20,25] [--directions 0,90,180,270]
[--steps 6] [--step-index 2] [--workers 2]``

Each case is ``python -m sims walk --robot ROBOT --steps N --push TORSO:F:0.1:T`` with the push
starting ``--lead`` s (0.05) after the lift-off of step ``--step-index``, run once as it is (step
adaptation on) and once with ``--no-step-adaptation``. Writes ``DIR/metrics.json`` (per case:
fell or not, steps, the footstep shifts), ``DIR/step_adaptation_table.md`` and
``DIR/step_adaptation.png``: for the first impulse/direction of ``--figure`` (default the
largest impulse, 90°), the footsteps, CoM and DCM (xi = c + c_d / omega, from the logged CoM)
seen from above, both runs. Runs execute in ``--workers`` processes (each a fresh walk).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from .campaign import TORSO_LINK
from .perturb import push_spec


def _push_start(robot: str, steps: int, k: int, lead: float) -> float:
    from wbc.robots import load_description

    d = load_description(robot).params("walk")  # the robot's gait timing (its description's [walk])
    if not 0 <= k < steps:
        raise ValueError(f"--step-index {k} must be in 0..{steps - 1}")
    return 1.0 + k * (d["t_single"] + d["t_double"]) + lead  # the walk's start phase lasts 1 s


def _run(case: dict) -> dict:
    from .cli import main

    argv = ["walk", "--robot", case["robot"], "--steps", str(case["steps"]), "--quiet", "--no-baseline",
            "--no-replay-timing", "--push", case["push"], "--out", case["out"]]
    if not case["adapt"]:
        argv.append("--no-step-adaptation")
    elif case.get("step_timing"):
        argv.append("--step-timing")
    t0 = time.perf_counter()
    rc = main(argv)
    m = json.loads((Path(case["out"]) / "metrics.json").read_text())
    return {**{k: case[k] for k in ("impulse", "direction", "adapt", "push", "push_start_s", "out")}, "rc": rc,
            "fell": m["fell"], "fell_at_s": m["fell_at_s"], "steps": m["steps"], "wall_s": time.perf_counter() - t0,
            "shifts": m.get("step_adaptations") or [], "max_foot_slip_m": m["max_foot_slip_m"]}


def _largest_move(shifts) -> float:
    """The largest distance a footstep ended from its original place: a shift of step s moves
    footsteps s, s+1, ..., so footstep k moved by the sum of the shifts of steps <= k."""
    steps = sorted({ev["step"] for ev in shifts})
    return max((float(np.hypot(*sum((np.asarray(ev["delta"]) for ev in shifts if ev["step"] <= k), np.zeros(2))))
                for k in steps), default=0.0)


def _top_view(results, out: Path, z_c: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    omega = math.sqrt(9.81 / z_c)
    fig, ax = plt.subplots(figsize=(10, 4.8))
    for r, colour in zip(results, ("tab:blue", "tab:red")):
        log = np.load(Path(r["out"]) / "log.npz")
        m = json.loads((Path(r["out"]) / "metrics.json").read_text())
        t, c = log["t"], log["com"][:, :2]
        xi = c + np.gradient(c, t, axis=0) / omega
        label = "adaptation on" if r["adapt"] else "fixed footsteps"
        fell = f", fell at {r['fell_at_s']:.2f} s" if r["fell"] else ""
        ax.plot(c[:, 0], c[:, 1], color=colour, lw=1, label=f"CoM, {label}{fell}")
        ax.plot(xi[:, 0], xi[:, 1], color=colour, lw=1, ls="--", label=f"DCM, {label}")
        for td in m["touchdowns"]:
            ax.plot(*td["position"][:2], marker="s", ms=9, mfc="none", mec=colour)
        for ev in r["shifts"]:
            ax.plot(*ev["target"], marker="x", color=colour, ms=4, alpha=0.4)
        if r["adapt"]:  # the push: an arrow from the CoM when it starts, 0.01 m per N·s
            k = int(np.searchsorted(t, r["push_start_s"]))
            a = math.radians(r["direction"])
            ax.annotate("", xy=c[k] + 0.01 * r["impulse"] * np.array([math.cos(a), math.sin(a)]), xytext=c[k],
                        arrowprops={"arrowstyle": "->", "color": "k"})
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    a = results[0]
    ax.set_title(f"push {a['impulse']:g} N·s toward {a['direction']:g}° at {a['push_start_s']:.2f} s (arrow); "
                 "squares: touch-downs, x: the adapter's targets", fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2)
    fig.tight_layout()
    fig.savefig(out / "step_adaptation.png", dpi=110)
    plt.close(fig)


def _table(results, impulses, directions) -> list[str]:
    rows = ["| impulse [N·s] | direction [°] | adaptation on | fixed footsteps | largest footstep move [m] |",
            "|---|---|---|---|---|"]
    for imp in impulses:
        for d in directions:
            on, off = (next(r for r in results if r["impulse"] == imp and r["direction"] == d and r["adapt"] is x)
                       for x in (True, False))
            shift = _largest_move(on["shifts"])
            rows.append(f"| {imp:g} | {d:g} | {'fell' if on['fell'] else 'walked'} | "
                        f"{'fell' if off['fell'] else 'walked'} | {shift:.3f} |")
    return rows


def _parser() -> argparse.ArgumentParser:
    """The demo's command line."""
    p = argparse.ArgumentParser(prog="python -m sims.step_adaptation_demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="talos", choices=["talos", "g1"])
    p.add_argument("--steps", type=int, default=6)
    p.add_argument("--step-index", type=int, default=2, help="the step whose single support is pushed")
    p.add_argument("--lead", type=float, default=0.05, help="push start after that step's lift-off [s]")
    p.add_argument("--impulses", default="15,20,25", help="N·s, comma-separated (0.1 s pushes)")
    p.add_argument("--directions", default="0,90,180,270", help="degrees, 0 = +x (forward), 90 = +y (left)")
    p.add_argument("--figure", default=None, help="IMPULSE,DIRECTION of the figure's case (default: the largest, 90)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--step-timing", action="store_true", help="the adapted runs also adapt the step time (walk --step-timing)")
    p.add_argument("--replot", action="store_true", help="only redraw the figure from DIR's runs (for --figure)")
    p.add_argument("--out", type=Path, required=True)
    return p


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    try:
        impulses = [float(x) for x in a.impulses.split(",")]
        directions = [float(x) for x in a.directions.split(",")]
        fig_case = tuple(float(x) for x in a.figure.split(",")) if a.figure else (max(impulses), 90.0)
    except ValueError:
        print("error: --impulses, --directions and --figure take comma-separated numbers", file=sys.stderr)
        return 2
    if a.replot:
        return _replot(a, fig_case)
    try:
        start = _push_start(a.robot, a.steps, a.step_index, a.lead)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    cases = _cases(a, impulses, directions, start)
    a.out.mkdir(parents=True, exist_ok=True)
    results = _run_all(cases, a, start)
    rows = _table(results, impulses, directions)
    (a.out / "step_adaptation_table.md").write_text("\n".join(rows) + "\n")
    summary = {"robot": a.robot, "steps": a.steps, "push_start_s": start, "push_duration_s": 0.1, "cases": results,
               "held_with_adaptation": sum(not r["fell"] for r in results if r["adapt"]),
               "held_without": sum(not r["fell"] for r in results if not r["adapt"]), "cases_per_mode": len(results) // 2}
    (a.out / "metrics.json").write_text(json.dumps(summary, indent=1))
    pair = [r for r in results if (r["impulse"], r["direction"]) == fig_case]
    if len(pair) == 2:
        z_c = float(np.load(Path(pair[0]["out"]) / "log.npz")["com"][0, 2])
        _top_view(sorted(pair, key=lambda r: not r["adapt"]), a.out, z_c)
    print("\n".join(rows))
    print(f"with adaptation {summary['held_with_adaptation']}/{summary['cases_per_mode']} walked, "
          f"without {summary['held_without']}/{summary['cases_per_mode']}; outputs in {a.out}/")
    return 0


def _replot(a, fig_case) -> int:
    """Redraw the figure and the table from the runs recorded in ``--out``'s metrics.json."""
    if not (a.out / "metrics.json").is_file():
        print(f"error: no {a.out}/metrics.json to replot (run the cases first)", file=sys.stderr)
        return 2
    results = json.loads((a.out / "metrics.json").read_text())["cases"]
    pair = sorted((r for r in results if (r["impulse"], r["direction"]) == fig_case), key=lambda r: not r["adapt"])
    if len(pair) != 2:
        print(f"error: no runs of {fig_case} in {a.out}/metrics.json", file=sys.stderr)
        return 2
    _top_view(pair, a.out, float(np.load(Path(pair[0]["out"]) / "log.npz")["com"][0, 2]))
    rows = _table(results, sorted({r["impulse"] for r in results}), sorted({r["direction"] for r in results}))
    (a.out / "step_adaptation_table.md").write_text("\n".join(rows) + "\n")
    print("\n".join(rows))
    print(f"figure in {a.out}/step_adaptation.png")
    return 0


def _cases(a, impulses, directions, start: float) -> list[dict]:
    """One walk per impulse, direction and adaptation on/off, pushed on the torso for 0.1 s at ``start``."""
    link = TORSO_LINK.get(a.robot, "torso_link")
    cases = []
    for imp in impulses:
        for d in directions:
            s = push_spec(link, imp, d, 0.1, start)
            push = f"{link}:{','.join(repr(float(f)) for f in s.force)}:0.1:{start!r}"
            for adapt in (True, False):
                name = f"i{imp:g}_d{d:g}_{'adapt' if adapt else 'fixed'}"
                cases.append({"robot": a.robot, "steps": a.steps, "impulse": imp, "direction": d, "adapt": adapt,
                              "push_start_s": start, "step_timing": a.step_timing,
                              "push": push, "out": str(a.out / "runs" / name)})
    return cases


def _run_all(cases: list, a, start: float) -> list[dict]:
    """Run the walks on ``--workers`` processes, printing each outcome as it arrives."""
    results = []
    print(f"{len(cases)} walks ({a.robot}, {a.steps} steps, push at {start:.2f} s), {a.workers} workers", file=sys.stderr)
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        for r in pool.map(_run, cases):
            results.append(r)
            print(f"  [{len(results)}/{len(cases)}] {r['impulse']:g} N·s toward {r['direction']:g}°, "
                  f"{'adaptation' if r['adapt'] else 'fixed    '}: {'FELL' if r['fell'] else 'walked'} "
                  f"({r['steps']} steps, {len(r['shifts'])} shifts, {r['wall_s']:.0f} s)", file=sys.stderr, flush=True)
    return results

if __name__ == "__main__":
    sys.exit(main())
