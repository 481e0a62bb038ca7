"""Command line shared by every behaviour: ``python -m sims BEHAVIOUR [options]``.

Examples::

    python -m sims stand --robot talos --duration 5 --push torso_2_link:150,0,0:0.1:1.0 --out runs/stand
    python -m sims stand --robot g1 --video --out runs/stand_g1
    python -m sims view runs/stand            # replay a run folder in the browser
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import wbc
from wbc.robots import builtin_names, description_path

from .perturb import Perturbations
from .runner import PushSpec, RunConfig, Runner
from .summary import summary_lines


def _common(p: argparse.ArgumentParser, duration: float) -> None:
    p.add_argument("--robot", default="talos", metavar="NAME|FILE.toml", type=robot_argument,
                   help=f"a robot description: a built-in one ({', '.join(builtin_names())}) or the path of a "
                        "description file (docs/extending.md, 'Add a robot')")
    p.add_argument("--duration", type=float, default=duration,
                   help="simulated time [s] (default: the behaviour's own length)")
    p.add_argument("--push", action="append", default=[], metavar="LINK:FX,FY,FZ:DURATION:START",
                   help="external force on a link, newtons in the world frame, seconds; repeatable")
    p.add_argument("--out", type=Path, default=None, help="output folder (log.npz, metrics.json, plots, video)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random choice")
    p.add_argument("--plant", default="pybullet", choices=["pybullet", "mujoco"],
                   help="physics engine (mujoco: pip install .[mujoco]; docs/mujoco.md)")
    p.add_argument("--video", action="store_true",
                   help="render a headless MP4 video into --out (PyBullet's TinyRenderer, MuJoCo's offscreen OpenGL)")
    p.add_argument("--gui", action="store_true", help="watch it live in the PyBullet GUI (needs a display)")
    p.add_argument("--realtime", action="store_true", help="pace the simulation at wall-clock speed")
    p.add_argument("--controller", default="qp", choices=["qp", "closed_form"], help="QP (default) or the paper's closed form")
    p.add_argument("--solver", default="proxsuite", help="QP back-end: proxsuite (default), osqp, daqp, ...")
    p.add_argument("--rate", type=float, default=1000.0,
                   help="control rate [Hz]: 1000/N for a whole N (the plant steps at 1 kHz)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--print-metrics", action="store_true",
                   help="print the whole metrics dictionary as JSON (it is always written to --out/metrics.json)")
    p.add_argument("--no-baseline", action="store_true",
                   help="skip timing the benchmark's case (a) before and after the run (benchmark_case_a_us)")
    p.add_argument("--joint-limits", action=argparse.BooleanOptionalAction, default=None,
                   help="the QP's q̈ bounds that keep the joints inside their URDF limits "
                        "(wbc.JointLimits in QPController(limits=[...]); default: the behaviour's own, on for window)")
    p.add_argument("--warm-active-set", action=argparse.BooleanOptionalAction, default=None,
                   help="the QP answers an active step with its last active set before calling the back-end "
                        "(QPController(warm_active_set=...); default: the behaviour's own, off for ladder)")
    p.add_argument("--replay-timing", action=argparse.BooleanOptionalAction, default=None,
                   help="after the run, replay its control steps without the plant and report the controller's "
                        "time back to back (controller_time_replayed_us; default: on for walk)")
    add_perturbation_arguments(p)


def robot_argument(value: str) -> str:
    """``--robot``: a built-in description's name or an existing description file (its
    contents are checked when the robot is loaded)."""
    try:
        description_path(value)
    except wbc.WbcError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def add_perturbation_arguments(p: argparse.ArgumentParser) -> None:
    """The plant perturbations of :mod:`sims.perturb`, common to every behaviour."""
    g = p.add_argument_group("plant perturbations (sims.perturb; the controller keeps its nominal model)")
    g.add_argument("--mass-scale", type=float, default=1.0, metavar="S", help="every link's mass and inertia x S in the plant")
    g.add_argument("--com-offset", default=None, metavar="X,Y,Z",
                   help="move the torso's centre of mass in the plant [m, torso frame]")
    g.add_argument("--friction", type=float, default=None, metavar="MU",
                   help="ground friction coefficient in the plant (default: the behaviour's; "
                        "the ladder's rungs keep --rung-friction)")
    g.add_argument("--torque-noise", type=float, default=0.0, metavar="SIGMA",
                   help="white torque noise added to every joint at every plant step [N·m, std dev]")
    g.add_argument("--torque-bias", type=float, default=0.0, metavar="SIGMA",
                   help="constant torque offset per joint, drawn once per run from N(0, SIGMA²) [N·m]")
    g.add_argument("--latency", type=float, default=0.0, metavar="MS",
                   help="the torque reaches the plant MS ms after the state it was computed from (whole plant steps)")
    g.add_argument("--state-noise", default=None, metavar="SIGMA_Q,SIGMA_V[,SIGMA_ORI,SIGMA_GYRO]",
                   help="white noise on what the controller reads: joint positions [rad] and velocities [rad/s], "
                        "base orientation [rad] and angular velocity [rad/s]; 'real': an encoder and IMU's figures")
    g.add_argument("--random-pushes", default=None, metavar="N:IMPULSE_MAX[:DURATION[:T0,T1[:LINK]]]",
                   help="N torso pushes, impulse uniform in [0, IMPULSE_MAX] N·s, horizontal direction uniform, "
                        "DURATION s (0.1), start uniform in [T0, T1] s; drawn from --seed")


def build_parser() -> argparse.ArgumentParser:
    from .behaviours import BEHAVIOURS

    parser = argparse.ArgumentParser(prog="python -m sims", description="PyBullet demos of contact-consistent whole-body control")
    sub = parser.add_subparsers(dest="behaviour", required=True)
    for name, cls in BEHAVIOURS.items():
        p = sub.add_parser(name, help=cls.help, description=(cls.__doc__ or "").strip().split("\n\n")[0])
        _common(p, cls.default_duration)
        cls.add_arguments(p)
    p = sub.add_parser("push-sweep", help="standing under torso pushes: a campaign over impulse x direction "
                                          "(--mode bisect: the largest force per direction)")
    _common(p, 4.0)
    BEHAVIOURS["stand"].add_arguments(p)
    p.add_argument("--push-duration", type=float, default=0.1, help="duration of each push [s]")
    p.add_argument("--directions", default="front,side", help="comma-separated: front, back, side (--mode bisect)")
    p.add_argument("--mode", default="campaign", choices=["campaign", "bisect"],
                   help="campaign: success over push impulse x direction on Ray (sims.campaign; --runs, --workers, "
                        "--impulse-max); bisect: the largest force per direction by bisection")
    p.add_argument("--runs", type=int, default=60, help="runs of the campaign mode")
    p.add_argument("--impulse-max", type=float, default=60.0, help="largest impulse sampled in campaign mode [N·s]")
    p.add_argument("--workers", type=int, default=None, help="campaign mode: Ray workers (default: the CPUs)")
    p.add_argument("--address", default=None, help="campaign mode: an existing Ray cluster (ray://HOST:PORT)")
    p.add_argument("--resume", action="store_true", help="campaign mode: skip the runs already in --out/campaign.json")
    p.add_argument("--serial", action="store_true", help="campaign mode: no Ray, the runs one after another")
    sub.add_parser("campaign", add_help=False, help="Monte Carlo runs of a behaviour over sampled perturbations, on Ray "
                                                   "(python -m sims campaign --help)")
    from .viewer.cli import add_arguments as add_view_arguments

    add_view_arguments(sub.add_parser("view", help="replay run folders in the browser (3D, timeline, overlays; docs/viewer.md)"))
    return parser


def make_behaviour(args):
    from .behaviours import BEHAVIOURS

    robot = wbc.load_robot(args.robot)
    name = "stand" if args.behaviour == "push-sweep" else args.behaviour
    beh = BEHAVIOURS[name].from_args(robot, args)
    for flag, attr in (("--joint-limits", "joint_limits"), ("--warm-active-set", "warm_active_set")):
        value = getattr(args, attr, None)
        if value is None:
            continue
        if not hasattr(beh.controller, attr):
            raise wbc.WbcError(f"{flag} needs the QP controller ({type(beh.controller).__name__} has no {attr})")
        setattr(beh.controller, attr, bool(value))
    return beh


def control_period(rate_hz: float, dt: float = RunConfig.dt) -> int:
    """The control period in plant steps for ``--rate``: a whole number N of the plant's steps
    (rate = 1/(N dt)); any other rate is refused, naming the valid ones (rounding 300 Hz to a
    period of 3 ms would silently run at 333 Hz)."""
    plant_hz = 1.0 / dt
    n = plant_hz / rate_hz if rate_hz > 0 else math.inf
    if not (math.isfinite(n) and n >= 1.0 - 1e-9 and abs(n - round(n)) < 1e-9 * n):
        valid = ", ".join(f"{plant_hz / k:g}" for k in (1, 2, 4, 5, 8, 10, 20, 25, 40, 50))
        raise wbc.WbcError(f"--rate {rate_hz:g} Hz: the control period must be a whole number of the plant's "
                           f"{dt * 1e3:g} ms steps, i.e. {plant_hz:g}/N Hz (valid: {valid}, ...)")
    return round(n)


def run_once(args, pushes=None, out=None, quiet=None) -> dict:
    period = control_period(args.rate)
    beh = make_behaviour(args)
    specs = [PushSpec.parse(p) for p in args.push] if pushes is None else pushes
    beh.pushes = specs
    duration = args.duration if args.duration is not None else getattr(beh, "duration", 5.0)
    cfg = RunConfig(duration=duration, pushes=specs, seed=args.seed, video=args.video, gui=args.gui,
                    realtime=args.realtime, out=args.out if out is None else out,
                    quiet=args.quiet if quiet is None else quiet,
                    control_period=period,
                    baseline=not args.no_baseline, perturbations=Perturbations.from_args(args),
                    plant=args.plant)
    replay = args.replay_timing if args.replay_timing is not None else type(beh).replay_timing
    if replay:
        def fresh():
            b = make_behaviour(args)
            b.pushes = specs
            return b

        cfg.replay_factory = fresh
    return Runner(beh, cfg).run()


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["campaign"]:  # its own parser: the behaviour's flags pass through to every run
        from .campaign import main as campaign_main

        return campaign_main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        if args.behaviour == "view":
            from .viewer.cli import main as view

            return view(args)
        if args.behaviour == "push-sweep" and args.mode == "campaign":
            from .campaign import push_map_main

            return push_map_main(argv[1:], args)
        if args.behaviour == "push-sweep":
            from .sweep import push_sweep

            result = push_sweep(args)
        else:
            result = run_once(args)
    except wbc.WbcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.behaviour == "push-sweep" or args.print_metrics:
        print(json.dumps(result, indent=2, default=float))
    if args.behaviour != "push-sweep":
        print("\n".join(summary_lines(result, args.out)))
    elif args.out is not None:
        print(f"outputs in {args.out}/", file=sys.stderr)
    return 0
