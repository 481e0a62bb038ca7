"""Campaign throughput: the same runs one after another in one process, then as a campaign on
a local Ray with W workers, in one session: ``python -m sims.campaign_bench --runs 8 --workers
2 -- walk --steps 2`` (the behaviour and its flags after ``--``). Prints and writes (``--out``)
the wall times, each run's wall time (median, p95) in both modes, and the ratio parallel /
serial, with and without Ray's start-up.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .bench.timing import machine_info


def _run(argv) -> tuple[float, dict]:
    from .campaign import main

    t0 = time.perf_counter()
    if main(argv) != 0:
        raise SystemExit(f"campaign failed: {argv}")
    wall = time.perf_counter() - t0
    out = Path(argv[argv.index("--out") + 1])
    return wall, json.loads((out / "campaign.json").read_text())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m sims.campaign_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=8)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=None, help="folder for campaign_bench.json")
    p.add_argument("behaviour", nargs=argparse.REMAINDER, help="-- BEHAVIOUR [flags]")
    args = p.parse_args(argv)
    beh = [a for a in args.behaviour if a != "--"] or ["walk", "--steps", "2"]
    tmp = Path(tempfile.mkdtemp(prefix="campaign_bench_"))
    common = [beh[0], "--runs", str(args.runs), *beh[1:]]
    load = [os.getloadavg()[0]]  # the other jobs' share of the cores decides the ratio as much as Ray does
    serial_wall, serial = _run(common + ["--serial", "--out", str(tmp / "serial")])
    load.append(os.getloadavg()[0])
    par_wall, par = _run(common + ["--workers", str(args.workers), "--out", str(tmp / "ray")])
    load.append(os.getloadavg()[0])

    def stats(data):
        w = np.array([r["wall_s"] for r in data["runs"] if r["status"] == "done"])
        return {"median": float(np.median(w)), "p95": float(np.percentile(w, 95))} if w.size else None

    res = {"runs": args.runs, "workers": args.workers, "behaviour": beh,
           "serial_wall_s": serial_wall, "ray_wall_s": par_wall, "ray_wall_s_without_start": par["wall_s"],
           "ratio": par_wall / serial_wall, "ratio_without_start": par["wall_s"] / serial_wall,
           "run_wall_s_serial": stats(serial), "run_wall_s_ray": stats(par),
           "successes": [serial["summary"]["successes"], par["summary"]["successes"]],
           "load_average_1min": {"before": load[0], "after_serial": load[1], "after_ray": load[2]},
           "machine": machine_info()}
    print(json.dumps(res, indent=2))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "campaign_bench.json").write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
