"""Per-step cost of collision avoidance: ``python -m sims.bench.collision [--json FILE]``.

The benchmark's ``double_support_hand`` case (:func:`sims.bench.controllers.build_case`: Talos, both feet,
CoM + torso + right hand + posture, ProxSuite QP) on its slowly varying trajectory, timed with
and without a :class:`~wbc.collision.CollisionAvoidance`, round-robin in one run:

- ``none``: no collision object (the baseline).
- ``far``: 16 capsules on the limbs, torso, pelvis and head (:func:`~wbc.collision.fitted_capsules`)
  against a ladder 1.5 m ahead of the pelvis (10 cylinder rungs, 2 box rails) and 6 self pairs
  (hands and forearms against the torso, hands against the thighs): 198 pairs, none but the
  forearm–torso pairs within the influence distance (0.1 m), so the bounding-sphere prefilter
  answers almost every pair.
- ``near``: the same ladder 0.35 m ahead of the pelvis: the thighs and shins are 7 cm from the
  lowest rung and the rails (about 8 rows in the QP at every step, not binding).
- ``near_urdf``: the URDF's own collision meshes (convex hulls, :func:`~wbc.collision.urdf_shapes`)
  of the same links instead of capsules, the ladder 0.30 m ahead (the meshes are slimmer than
  their bounding capsules: 6 pairs within d_i).

Reported per variant: median and p95 µs of the whole ``compute`` call, of the collision part
alone (``CollisionAvoidance.last_compute_us``: placements, prefilter, coal, Jacobians), the
mean number of pairs within d_i, and the ratios of the step to ``none``'s median in the same run.
"""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin

from .controllers import build_case
from .timing import bench_main, machine_info, summary, time_steps

LINKS = [f"{side}_{i}_link" for side in ("leg_left", "leg_right") for i in (3, 4, 6)]
LINKS += [f"{side}_{i}_link" for side in ("arm_left", "arm_right") for i in (3, 4, 5)]
LINKS += ["gripper_left_base_link", "gripper_right_base_link", "torso_2_link", "head_2_link"]
SELF_PAIRS = [("gripper_left_base_link", "torso_2_link"), ("gripper_right_base_link", "torso_2_link"),
              ("arm_left_5_link", "torso_2_link"), ("arm_right_5_link", "torso_2_link"),
              ("gripper_left_base_link", "leg_left_3_link"), ("gripper_right_base_link", "leg_right_3_link")]


def ladder(distance: float, rungs: int = 10, spacing: float = 0.25):
    """Cylinder rungs (radius 2 cm, 0.5 m wide) every ``spacing`` m from 0.1 m up, at x =
    ``distance``, and two box rails at y = ±0.3 m."""
    from wbc.collision import Obstacle

    across = pin.SE3(pin.rpy.rpyToMatrix(np.pi / 2, 0, 0), np.zeros(3))
    obs = []
    for i in range(rungs):
        M = pin.SE3(across.rotation, np.array([distance, 0.0, 0.1 + i * spacing]))
        obs.append(Obstacle.cylinder(f"rung_{i}", 0.02, 0.5, M))
    height = 0.1 + rungs * spacing
    for side, y in (("left", 0.3), ("right", -0.3)):
        obs.append(Obstacle.box(f"rail_{side}", (0.04, 0.04, height), (distance, y, height / 2)))
    return obs


def collision_object(robot, variant: str):
    from wbc.collision import CollisionAvoidance, fitted_capsules, urdf_shapes

    robot.update(robot.q_reference(), np.zeros(robot.nv))
    pelvis_x = robot.frame_placement("base_link").translation[0]
    obstacles = ladder(pelvis_x + {"far": 1.5, "near": 0.35, "near_urdf": 0.30}[variant])
    if variant == "near_urdf":
        shapes = urdf_shapes(robot, LINKS)
        by_link = {s.frame: s.name for s in shapes}
    else:
        shapes = fitted_capsules(robot, LINKS)
        by_link = {s.frame: s.name for s in shapes}
    self_pairs = [(by_link[a], by_link[b]) for a, b in SELF_PAIRS]
    return CollisionAvoidance(robot, shapes, obstacles, self_pairs=self_pairs, security_distance=0.02,
                              influence_distance=0.10)


def run_variant(robot, variant: str, steps: int, warmup: int) -> dict:
    ctrl, q0 = build_case(robot, "double_support_hand", "qp", "proxsuite")
    ca = None
    if variant != "none":
        ca = collision_object(robot, variant)
        ctrl.limits.append(ca)
    coll, near = [], []
    fails = [0]

    def record(res):
        fails[0] += not res.status.ok
        if ca is not None:
            coll.append(ca.last_compute_us)
            near.append(len(ca.last_pairs))

    w = time_steps(robot, ctrl, q0, steps, warmup, record)
    out = {**summary(w), "steps": steps, "failed_steps": fails[0]}
    if ca is not None:
        c = summary(coll)
        out.update({"collision_median_us": c["median_us"], "collision_p95_us": c["p95_us"],
                    "pairs": len(ca.pairs), "mean_pairs_within_di": float(np.mean(near))})
    return out


def run(steps: int = 1000, warmup: int = 100, repeat: int = 3, variants=("none", "far", "near", "near_urdf")) -> dict:
    import wbc

    robot = wbc.load_robot("talos")
    res: dict = {}
    for r in range(max(1, repeat)):
        for variant in variants:  # round-robin: a slow phase of the machine hits every variant alike
            print(f"repeat {r + 1}/{repeat}: {variant}", flush=True)
            got = run_variant(robot, variant, steps, warmup)
            if variant not in res or got["median_us"] < res[variant]["median_us"]:
                res[variant] = got
    base = res.get("none")
    if base is not None:
        for got in res.values():
            got["ratio_median_to_none"] = got["median_us"] / base["median_us"]
            got["extra_median_us"] = got["median_us"] - base["median_us"]
    return {"machine": machine_info(), "settings": {"steps": steps, "warmup": warmup, "repeat": repeat,
                                                    "case": "double_support_hand", "solver": "proxsuite"},
            "variants": res}


def format_table(result: dict) -> str:
    rows = ["variant      pairs  near  step med  step p95  ratio  collision med  collision p95"]
    for name, r in result["variants"].items():
        rows.append(f"{name:<12} {r.get('pairs', 0):>5} {r.get('mean_pairs_within_di', 0):>5.1f} {r['median_us']:>9.1f} "
                    f"{r['p95_us']:>9.1f} {r.get('ratio_median_to_none', 1):>6.2f} {r.get('collision_median_us', 0):>14.1f} "
                    f"{r.get('collision_p95_us', 0):>14.1f}")
    return "\n".join(rows)


def main(argv=None) -> int:
    return bench_main(argv, prog="python -m sims.bench.collision", doc=__doc__, run=run, format_table=format_table,
                      steps=1000, warmup=100, repeat=3)


if __name__ == "__main__":
    sys.exit(main())
