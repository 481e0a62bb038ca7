"""Largest push standing survives: a bisection on the push magnitude, per direction.

A trial survives when the robot does not fall, no foot lifts (measured normal force stays
above 5 N on both soles) and no foot tilts more than 1°: a push absorbed without stepping and without a foot
lifting.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from .runner import PushSpec

DIRECTIONS = {"front": (1.0, 0.0, 0.0), "back": (-1.0, 0.0, 0.0), "side": (0.0, 1.0, 0.0)}


def survived(m: dict) -> bool:
    return (not m["fell"]) and (m["min_normal_force_n"] or 0.0) > 5.0 and m["max_foot_tilt_deg"] < 1.0


def push_sweep(args, lo: float = 0.0, hi: float = 1200.0, tol: float = 10.0) -> dict:
    from .cli import run_once

    link = "torso_2_link" if args.robot == "talos" else "torso_link"
    start, dur = 1.0, args.push_duration
    args.no_baseline = True  # the trials' timings are not what a sweep reports
    result = {"robot": args.robot, "link": link, "push_duration_s": dur, "criterion": __doc__.strip().split("\n\n")[1],
              "directions": {}}
    for name in args.directions.split(","):
        d = np.array(DIRECTIONS[name])
        a, b = lo, hi
        trials = []
        while b - a > tol:
            f = 0.5 * (a + b)
            m = run_once(args, pushes=[PushSpec(link, f * d, dur, start)], out=None, quiet=True)
            ok = survived(m)
            trials.append({"force_n": f, "survived": ok, "fell": m["fell"], "min_normal_force_n": m["min_normal_force_n"],
                           "max_foot_tilt_deg": m["max_foot_tilt_deg"]})
            print(f"  [{name}] {f:7.1f} N for {dur} s: {'survived' if ok else 'failed'}", file=sys.stderr, flush=True)
            a, b = (f, b) if ok else (a, f)
        result["directions"][name] = {"max_force_n": a, "max_impulse_ns": a * dur, "trials": trials}
    if args.out is not None:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        with open(Path(args.out) / "push_sweep.json", "w") as fh:
            json.dump(result, fh, indent=2)
    return result
