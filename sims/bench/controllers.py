"""Per-step cost of the controllers on Talos: ``python -m sims.bench [--json FILE] [--steps N]``.

Cases (double support, single support, a hand task, active CoP bounds, the walking task set),
controllers (closed form; the QP on each back-end: soft, hard, back-end only) and what each
timed part covers are in docs/benchmark.md, "Cases and controllers".
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from wbc.solvers import DIRECT_STATUSES

from . import CONTROL_STEP_BOUND_US
from .timing import machine_info, summary, time_steps, trajectory, write_json

WEIGHTS = {"com": 1.0, "torso": 1.0, "swing": 1.0, "hand": 1.0, "posture": 1e-2}
CASES = ("double_support", "single_support", "double_support_hand")
#: η of every benchmarked QP. The benchmark's problems are fixed definitions, not the library's
#: defaults (η = 0.1): this is the value docs/bench*.json were measured at, and the one at which
#: ``double_support_cop`` keeps its CoP bounds active
ENERGY_WEIGHT = 1e-3
EXTRA_CASES = ("double_support_cop", "double_support_walking")
#: cases with soft QP tasks only (no closed form, no hard variant)
SOFT_QP_CASES = ("double_support_walking",)
BACKENDS = ("proxsuite", "osqp", "daqp")


def _single_support_state(robot, contact):
    """Half-sitting rolled about the support sole so that gravity passes through it."""
    from wbc.robot import roll_over_contact

    return roll_over_contact(robot, robot.q_reference(), contact.frame)


def build_case(robot, case: str, controller: str, backend: str = "proxsuite", hard: bool = False,
               shortcut: bool = True):
    """(controller object, base configuration) of one benchmark case."""

    import wbc
    from contacts import foot_contact
    from tasks import ComTask, FrameOrientationTask, FramePoseTask, PostureTask

    if case in SOFT_QP_CASES:
        if controller not in ("qp", "inlined") or hard:
            raise wbc.WbcError(f"bench case {case!r} has soft QP tasks only (no closed form, no hard variant)")
        ctrl, q0 = _walking_case(robot, backend, shortcut)
        if controller == "inlined":
            from .floor import InlinedWalkingStep

            ctrl = InlinedWalkingStep(ctrl)
        return ctrl, q0
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    if case == "single_support":
        contacts = [left]
        q0 = _single_support_state(robot, left)
    else:
        contacts = [left, right]
        q0 = robot.q_reference()
    robot.update(q0, np.zeros(robot.nv))
    cf = controller == "closed_form"
    motion_hard = cf or hard
    com_ref = robot.com + np.array([0.05, 0.0, 0.0]) if case == "double_support_cop" else robot.com.copy()
    tasks = [
        ComTask(com_ref, kp=50.0, weight=WEIGHTS["com"], hard=motion_hard),
        FrameOrientationTask("torso_2_link", robot.frame_placement("torso_2_link").rotation, name="torso", kp=20.0,
                             weight=WEIGHTS["torso"], hard=motion_hard),
    ]
    if case == "single_support":
        target = robot.frame_placement("right_sole_link").copy()
        target.translation = target.translation + np.array([0.0, 0.0, 0.03])
        tasks.append(FramePoseTask("right_sole_link", target, name="swing", kp=100.0, weight=WEIGHTS["swing"], hard=motion_hard))
    elif case == "double_support_hand":
        target = robot.frame_placement("gripper_right_base_link").copy()
        target.translation = target.translation + np.array([0.05, 0.0, 0.05])
        tasks.append(FramePoseTask("gripper_right_base_link", target, name="hand", kp=50.0, weight=WEIGHTS["hand"],
                                   hard=motion_hard))
    tasks.append(PostureTask(robot, q0, kp=10.0, weight=WEIGHTS["posture"], priority=1 if cf else 0))
    if cf:
        ctrl = wbc.ClosedFormController(robot, contacts, tasks)
    else:
        ctrl = wbc.QPController(robot, contacts, tasks, solver=backend, inactive_shortcut=shortcut,
                                energy_weight=ENERGY_WEIGHT)
    return ctrl, q0


def _walking_case(robot, backend: str, shortcut: bool):
    """``double_support_walking``: the walking controller's double-support tasks, soft, η = 0.1."""
    import wbc
    from contacts import foot_contact
    from tasks import ComTask, FootMomentTask, FootShearTask, FrameOrientationTask, PostureTask

    q0 = robot.q_reference()
    robot.update(q0, np.zeros(robot.nv))
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    tasks = [ComTask(robot.com.copy(), kp=50.0)]
    for name, frame in (("pelvis", "base_link"), ("torso", "torso_2_link"), ("head", "head_2_link")):
        tasks.append(FrameOrientationTask(frame, robot.frame_placement(frame).rotation, name=name, kp=20.0))
    legs = [j for j in robot.actuated_joint_names if j.startswith(("leg", "torso", "head"))]
    arms = [j for j in robot.actuated_joint_names if j not in legs]
    tasks += [PostureTask(robot, q0, joints=legs, kp=10.0, weight=1e-2),
              PostureTask(robot, q0, joints=arms, name="arms", kp=10.0, weight=0.1),
              FootMomentTask(left, right, weight=1e-3), FootShearTask(left, right, weight=1e-3)]
    ctrl = wbc.QPController(robot, [left, right], tasks, solver=backend, inactive_shortcut=shortcut, energy_weight=0.1)
    return ctrl, q0


class CaseABaseline:
    """The benchmark's case (a) with the ProxSuite QP (the case of the control-step bound), ready
    to be timed again at any moment of a process: :meth:`measure` runs ``steps`` timed steps
    (after ``warmup``) and returns their median and p95 µs. The simulations time it just
    before and just after their control loop, so that their controller times can be read
    against a baseline of the same minute (this machine's speed drifts by up to ±40 %)."""

    def __init__(self, steps: int = 500, warmup: int = 100):
        import wbc

        self.robot = wbc.load_robot("talos")
        self.steps, self.warmup = int(steps), int(warmup)
        self.ctrl, self.q0 = build_case(self.robot, "double_support", "qp", "proxsuite")

    def measure(self) -> dict:
        r = run_controller(self.robot, self.ctrl, self.q0, self.steps, self.warmup)
        return {"median_us": r["median_us"], "p95_us": r["p95_us"]}


def run_controller(robot, ctrl, q0, steps: int, warmup: int) -> dict:
    """Time ``ctrl`` over ``steps`` steps (:func:`~sims.bench.timing.time_steps`): the whole
    step's median, p95 and max, each timed part's median and p95 (``status.timings_us``), and
    the fractions of steps that solved, fell back, relaxed or were answered directly."""
    parts: dict[str, list] = {}
    count = {"ok": 0, "fallback": 0, "relaxed": 0, "direct": 0}
    iters = []

    def record(res):
        st = res.status
        for key, val in st.timings_us.items():
            parts.setdefault(key, []).append(val)
        count["ok"] += bool(st.ok)
        count["fallback"] += bool(st.fallback)
        count["relaxed"] += bool(st.relaxed)
        count["direct"] += st.qp_status in DIRECT_STATUSES
        iters.append(st.iterations)
        if not np.all(np.isfinite(res.tau)):
            raise RuntimeError(f"non-finite torque from {ctrl.solver_name}")

    w = time_steps(robot, ctrl, q0, steps, warmup, record)
    return {
        **summary(w),
        "max_us": float(w.max()),
        "parts": {k: summary(v) for k, v in parts.items() if k != "total"},
        "steps": steps,
        "ok_fraction": count["ok"] / steps,
        "fallback_steps": count["fallback"],
        "relaxed_steps": count["relaxed"],
        "median_iterations": float(np.median(iters)),
        "direct_fraction": count["direct"] / steps,
    }


def run(steps: int = 2000, warmup: int = 200, cases=CASES, backends=BACKENDS, hard_variant: bool = True,
        repeat: int = 1, backend_variant: bool = True) -> dict:
    import wbc

    robot = wbc.load_robot("talos")
    out = {"machine": machine_info(), "settings": {"steps": steps, "warmup": warmup, "weights": WEIGHTS, "rate_hz": 1000,
                                                    "repeat": repeat}, "cases": {}}
    for case in cases:
        res = {}
        # (key, controller, back-end, hard motion tasks, inactive-set shortcut)
        soft_only = case in SOFT_QP_CASES
        variants = [] if soft_only else [("closed_form", "closed_form", None, False, True)]
        variants += [(f"qp_{b}", "qp", b, False, True) for b in backends]
        if soft_only:  # the same step written out by hand (sims.bench.floor): pure Python's floor
            variants.append(("inlined_floor", "inlined", None, False, True))
        if hard_variant and not soft_only:
            variants += [(f"qp_{b}_hard", "qp", b, True, True) for b in backends]
        if backend_variant:
            variants += [(f"qp_{b}_backend", "qp", b, False, False) for b in backends]
        # repetitions round-robin over the variants (a slow phase of the machine then hits
        # every variant alike), a fresh controller per run, the run with the lowest median kept
        for _ in range(max(1, repeat)):
            for key, kind, backend, hard, shortcut in variants:
                ctrl, q0 = build_case(robot, case, kind, backend or "proxsuite", hard, shortcut=shortcut)
                r = run_controller(robot, ctrl, q0, steps, warmup)
                if key not in res or r["median_us"] < res[key]["median_us"]:
                    res[key] = r
        out["cases"][case] = res
    return out


def format_table(result: dict) -> str:
    lines = []
    m = result["machine"]
    lines.append(f"machine: {m['cpu']} ({m['cores']} cores), Python {m['python']}, "
                 + ", ".join(f"{k} {v}" for k, v in m["packages"].items() if v))
    cols = ["model_update", "matrices", "qp_setup", "qp_solver", "solve", "report"]
    head = (f"{'case':<22} {'controller':<21} {'median':>7} {'p95':>7} | "
            + " ".join(f"{c:>13}" for c in cols) + "  iters  ok  direct")
    lines.append("µs per step (whole compute: median, p95 | parts: median/p95)")
    lines.append(head)
    lines.append("-" * len(head))
    for case, res in result["cases"].items():
        for ctrl, r in res.items():
            parts = " ".join(
                format((str(round(r['parts'][c]['median_us'])) + '/' + str(round(r['parts'][c]['p95_us'])))
                       if c in r['parts'] else '-', ">13")
                for c in cols)
            direct = f"{'-' if ctrl == 'closed_form' else format(r['direct_fraction'], '.0%'):>7}"
            lines.append(f"{case:<22} {ctrl:<21} {r['median_us']:7.0f} {r['p95_us']:7.0f} | {parts} "
                         f"{r['median_iterations']:6.0f} {r['ok_fraction']:4.0%} {direct}")
    return "\n".join(lines)


def markdown_table(result: dict) -> str:
    """The README's table: case, controller, median, p95 and the main parts (µs), and the
    fraction of steps the inactive-set shortcut answered (``direct``)."""
    cols = [("model_update", "model update"), ("matrices", "matrices"), ("solve", "solve")]
    lines = ["| case | controller | median | p95 | " + " | ".join(c[1] for c in cols) + " | direct |",
             "|---|---|---|---|" + "---|" * (len(cols) + 1)]
    for case, res in result["cases"].items():
        for ctrl, r in res.items():
            parts = " | ".join(str(round(r["parts"][c]["median_us"])) if c in r["parts"] else "-" for c, _ in cols)
            direct = "-" if ctrl == "closed_form" else f"{r['direct_fraction']:.0%}"
            lines.append(f"| {case} | {ctrl} | {r['median_us']:.0f} | {r['p95_us']:.0f} | {parts} | {direct} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sims.bench", description=__doc__.split("\n")[0])
    ap.add_argument("--json", metavar="FILE", help="write the results as JSON")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps per controller (default 2000)")
    ap.add_argument("--warmup", type=int, default=200, help="untimed steps first (default 200)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {','.join(CASES + EXTRA_CASES)}")
    ap.add_argument("--backends", default=",".join(BACKENDS), help="comma-separated QP back-ends")
    ap.add_argument("--no-hard", action="store_true", help="skip the hard-task QP variants")
    ap.add_argument("--no-backend", action="store_true",
                    help="skip the qp_<backend>_backend variants (every step solved by the back-end, no shortcut)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="runs per controller, the one with the lowest median kept (for a shared machine)")
    ap.add_argument("--markdown", metavar="JSON", help="print the README table of an earlier --json FILE and exit")
    args = ap.parse_args(argv)
    if args.markdown:
        with open(args.markdown) as f:
            print(markdown_table(json.load(f)))
        return 0
    cases = [c for c in args.cases.split(",") if c]
    for c in cases:
        if c not in CASES + EXTRA_CASES:
            ap.error(f"unknown case {c!r}; choose from {', '.join(CASES + EXTRA_CASES)}")
    backends = [b for b in args.backends.split(",") if b]
    result = run(args.steps, args.warmup, cases, backends, not args.no_hard, args.repeat, not args.no_backend)
    print(format_table(result))
    if args.json:
        write_json(args.json, result)
    return 0


__all__ = ["CONTROL_STEP_BOUND_US", "CaseABaseline", "build_case", "run_controller", "run", "machine_info", "trajectory",
           "write_json", "main"]


if __name__ == "__main__":
    sys.exit(main())
