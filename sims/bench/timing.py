"""The benchmarks' common parts: the timed loop, the trajectory it follows, the machine record.

:func:`time_steps` is the one loop every benchmark times a controller with: ``compute`` called
back to back along :func:`trajectory`, the untimed warm-up first, the wall time of each call
in µs (``time.perf_counter``). Results are summarised as median and p95 (docs/benchmark.md).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import sys
import time

import numpy as np


def _versions() -> dict:
    from importlib import metadata

    out = {}
    for mod, dist in (("numpy", "numpy"), ("scipy", "scipy"), ("pinocchio", "pin"), ("proxsuite", "proxsuite"),
                      ("osqp", "osqp"), ("daqp", "daqp"), ("qpsolvers", "qpsolvers")):
        try:
            out[mod] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            try:
                out[mod] = str(getattr(__import__(mod), "__version__", "?"))
            except Exception:  # pragma: no cover - optional
                out[mod] = None
    return out


def machine_info() -> dict:
    """CPU, cores, platform, Python and package versions, BLAS threads and the load average."""
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "packages": _versions(),
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS") or os.environ.get("OMP_NUM_THREADS"),
        "load_average_at_start": load,
    }


def trajectory(robot, q0, steps: int, dt: float = 1e-3, amplitude: float = 0.02, seed: int = 0):
    """Yield (q, v): every joint on a sinusoid of ``amplitude`` rad at 0.3–1 Hz about q0."""
    rng = np.random.default_rng(seed)
    nj = robot.nq - 7 if robot.floating_base else robot.nq
    freq = rng.uniform(0.3, 1.0, nj)
    phase = rng.uniform(0, 2 * np.pi, nj)
    lo = robot.model.lowerPositionLimit[-nj:]
    hi = robot.model.upperPositionLimit[-nj:]
    for i in range(steps):
        t = i * dt
        q = q0.copy()
        q[-nj:] = np.clip(q0[-nj:] + amplitude * np.sin(2 * np.pi * freq * t + phase), lo, hi)
        v = np.zeros(robot.nv)
        v[-nj:] = amplitude * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t + phase)
        yield q, v


def time_steps(robot, ctrl, q0, steps: int, warmup: int, on_step=None) -> np.ndarray:
    """Wall time (µs) of each of ``steps`` calls ``ctrl.compute(q, v)`` along :func:`trajectory`
    from ``q0``, after ``warmup`` untimed ones; ``on_step(result)`` is called after each timed
    call (outside the timed interval)."""
    wall = np.empty(steps)
    gc.collect()
    for i, (q, v) in enumerate(trajectory(robot, q0, warmup + steps)):
        t0 = time.perf_counter()
        res = ctrl.compute(q, v)
        t1 = time.perf_counter()
        if i < warmup:
            continue
        wall[i - warmup] = (t1 - t0) * 1e6
        if on_step is not None:
            on_step(res)
    return wall


def summary(times_us) -> dict:
    """``{"median_us", "p95_us"}`` of a series of times in µs."""
    t = np.asarray(times_us)
    return {"median_us": float(np.median(t)), "p95_us": float(np.percentile(t, 95))}


def write_json(path: str, result: dict) -> None:
    """Write a benchmark's result to ``path`` (its folder created) and say so."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as f:
        json.dump(result, f, indent=1)
    print(f"wrote {path}")


def bench_main(argv, *, prog: str, doc: str, run, format_table, steps: int, warmup: int, repeat: int) -> int:
    """The command line every timing benchmark shares: ``--steps`` (at least 10: a median and a
    p95 need that many), ``--warmup``, ``--repeat``, ``--json FILE``; calls
    ``run(steps, warmup, repeat)``, prints ``format_table(result)`` and writes the JSON. The
    defaults are the benchmark's own."""
    ap = argparse.ArgumentParser(prog=prog, description=doc.split("\n")[0])
    ap.add_argument("--steps", type=int, default=steps, help=f"timed steps per run (default {steps}, at least 10)")
    ap.add_argument("--warmup", type=int, default=warmup, help=f"untimed steps first (default {warmup})")
    ap.add_argument("--repeat", type=int, default=repeat,
                    help=f"runs per variant, round-robin, the lowest median kept (default {repeat})")
    ap.add_argument("--json", metavar="FILE", default=None, help="write the results as JSON")
    args = ap.parse_args(argv)
    if args.steps < 10 or args.warmup < 0 or args.repeat < 1:
        ap.error("--steps must be >= 10, --warmup >= 0, --repeat >= 1")
    result = run(args.steps, args.warmup, args.repeat)
    print(format_table(result))
    if args.json:
        write_json(args.json, result)
    return 0
