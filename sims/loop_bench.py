"""What a PyBullet step between two control steps costs a controller: ``python -m sims.loop_bench``.

The benchmark (``python -m sims.bench``) times control steps back to back, like the peers'
figures the control-step bound (``sims.bench.CONTROL_STEP_BOUND_US``) comes from. In a simulation every control step follows a
PyBullet step, which evicts the controller's code and data from the CPU caches, and the
controller then takes longer (the walking runs measure 1.3–1.7× their replayed time). This
script measures that effect alone, on the benchmark's own problems: each controller runs the
benchmark's trajectory twice, once back to back and once with a ``stepSimulation`` of Talos
standing on the ground plane between two timed steps (the plant is driven by the controller's
own torque and put back to its initial state every 500 steps, so that it keeps its contacts),
the two runs interleaved. Controllers:

- ``double_support/qp_proxsuite``: the benchmark's case (a), the control-step bound's case;
- ``double_support_walking/qp_proxsuite``: the walking controller's double-support step;
- ``double_support_walking/inlined_floor``: the same step written out by hand
  (:mod:`sims.bench.floor`), the floor of pure Python.

Printed as a table and, with ``--json FILE``, written as JSON: per controller the median and
p95 µs of both runs and their ratio.
"""

from __future__ import annotations

import gc
import sys
import time

import numpy as np

from .bench.timing import bench_main

CONTROLLERS = (("double_support", "qp"), ("double_support_walking", "qp"), ("double_support_walking", "inlined"))
RESET_EVERY = 500


def _label(case: str, kind: str) -> str:
    return f"{case}/{'inlined_floor' if kind == 'inlined' else 'qp_proxsuite'}"


def time_controller(robot, ctrl, q0, steps: int, warmup: int, plant=None) -> np.ndarray:
    """µs of each ``ctrl.compute`` on the benchmark's trajectory, with a plant step between two
    steps when ``plant`` is given (its torque: the controller's last one)."""
    from .bench.timing import trajectory

    out = []
    if plant is not None:
        plant.reset(q0)
    gc.collect()
    for i, (q, v) in enumerate(trajectory(robot, q0, warmup + steps)):
        t0 = time.perf_counter()
        res = ctrl.compute(q, v)
        t1 = time.perf_counter()
        if i >= warmup:
            out.append((t1 - t0) * 1e6)
        if plant is not None:
            if i % RESET_EVERY == RESET_EVERY - 1:
                plant.reset(q0)
            plant.step(res.tau)
    return np.asarray(out)


def run(steps: int = 2000, warmup: int = 200, repeat: int = 2) -> dict:
    import wbc

    from .bench.controllers import build_case, machine_info
    from .plant import PyBulletPlant

    robot = wbc.load_robot("talos")
    plant = PyBulletPlant(robot)
    result = {"machine": machine_info(), "settings": {"steps": steps, "warmup": warmup, "repeat": repeat,
                                                      "reset_every": RESET_EVERY}, "controllers": {}}
    best: dict = {}
    for _ in range(max(1, repeat)):  # interleaved: a slow phase of the machine hits both modes
        for case, kind in CONTROLLERS:
            for mode in ("back_to_back", "plant_between"):
                ctrl, q0 = build_case(robot, case, kind)
                t = time_controller(robot, ctrl, q0, steps, warmup, plant if mode == "plant_between" else None)
                r = {"median_us": float(np.median(t)), "p95_us": float(np.percentile(t, 95))}
                key = (_label(case, kind), mode)
                if key not in best or r["median_us"] < best[key]["median_us"]:
                    best[key] = r
    for (label, mode), r in best.items():
        result["controllers"].setdefault(label, {})[mode] = r
    for r in result["controllers"].values():
        r["ratio_median"] = r["plant_between"]["median_us"] / r["back_to_back"]["median_us"]
        r["ratio_p95"] = r["plant_between"]["p95_us"] / r["back_to_back"]["p95_us"]
    return result


def format_table(result: dict) -> str:
    head = f"{'controller':<40} {'back to back':>16} {'plant between':>16} {'ratio':>6}"
    lines = ["µs per control step, median / p95", head, "-" * len(head)]
    for label, r in result["controllers"].items():
        a, b = r["back_to_back"], r["plant_between"]
        lines.append(f"{label:<40} {a['median_us']:7.0f} / {a['p95_us']:6.0f} {b['median_us']:7.0f} / {b['p95_us']:6.0f} "
                     f"{r['ratio_median']:6.2f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    return bench_main(argv, prog="python -m sims.loop_bench", doc=__doc__, run=run, format_table=format_table,
                      steps=2000, warmup=200, repeat=2)


if __name__ == "__main__":
    sys.exit(main())
