"""Robustness campaigns: many runs of one behaviour over sampled perturbations, on Ray.

``python -m sims campaign BEHAVIOUR --runs N --sample NAME=LO:HI ... [--workers W]
[--address ray://HOST:PORT] --out DIR [the behaviour's own flags]``

Each run is the command line ``python -m sims BEHAVIOUR <the behaviour's flags> --seed S
<the sampled flags>``: the campaign draws, from one generator seeded by its ``--seed``, each
run's seed S and its sampled values (uniform in [LO, HI]; ``NAME=V`` fixes a value), in run
order, so run i is the same whatever N is, and ``campaign.json`` lists each run's seed,
parameters, exact command and metrics (or its error). Sampled names (:data:`PARAMETERS`):
the plant perturbations of :mod:`sims.perturb` (``mass-scale``, ``friction``,
``torque-noise``, ``torque-bias``, ``latency`` in ms, ``state-noise`` as a multiple of
:data:`sims.perturb.REAL_SENSORS`, ``com-offset-x|y|z`` in m), one push on the torso
(``push-impulse`` N·s, ``push-direction`` degrees, 0 = +x, ``push-time`` s, default 1.0,
``push-duration`` s, default 0.1), or any numeric option of the behaviour (``mu=0.4:1``).

Runs execute as Ray tasks: without ``--address`` on a local Ray instance started for the
campaign (``ray.init(address="local", num_cpus=W)``), with it on an existing cluster (whose
nodes have this toolbox installed, or get its packages with ``--ship-code``). A run that raises
is recorded (``status: error``, the exception and traceback) and a worker that dies
(``status: crashed``) too; ``--resume`` keeps every recorded run except the crashed ones
and runs the rest. ``--serial`` runs them one after another in this process, without Ray.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from wbc.exceptions import WbcError

from .perturb import REAL_SENSORS, TORSO_LINK
from .runner import _json_default

#: sampled name -> its unit (for tables and plots); other names are the behaviour's options
PARAMETERS = {
    "mass-scale": "×", "friction": "μ", "torque-noise": "N·m", "torque-bias": "N·m", "latency": "ms",
    "state-noise": "× real sensors", "com-offset-x": "m", "com-offset-y": "m", "com-offset-z": "m",
    "push-impulse": "N·s", "push-direction": "°", "push-time": "s", "push-duration": "s",
}
PUSH_DEFAULTS = {"push-time": 1.0, "push-duration": 0.1, "push-direction": 0.0}
#: flags added to every run unless the behaviour's flags set them: a campaign reports
#: outcomes, not per-run timings (replaying or timing case (a) would double a run's cost)
RUN_DEFAULTS = ((("--no-baseline",), "--no-baseline"), (("--replay-timing", "--no-replay-timing"), "--no-replay-timing"),
                (("--quiet",), "--quiet"))
SUCCESS = {
    "no-fall": "the robot did not fall (the behaviour's fallen(): base below 60 % of its height or tilted past 45°)",
    "feet-flat": "no fall, both soles loaded above 5 N and tilted less than 1° (push-sweep's criterion)",
    "jump": "no fall, flight of at least 0.1 s and a landing (the jump's metrics)",
}
#: metrics.json keys a campaign does not keep per run (large, per contact or per step kind)
DROP_KEYS = ("contacts", "controller_time_bound_us", "controller_time_replayed_by_step_us")
#: test hook: the process executing a run whose ``--seed`` is in this comma-separated list
#: exits at once (``os._exit``), as a worker that dies does (tests/test_campaign.py)
EXIT_SEEDS_ENV = "SIMS_CAMPAIGN_TEST_EXIT_SEEDS"


def succeeded(criterion: str, m: dict) -> bool:
    if m.get("fell"):
        return False
    if criterion == "feet-flat":
        return (m.get("min_normal_force_n") or 0.0) > 5.0 and m.get("max_foot_tilt_deg", 90.0) < 1.0
    if criterion == "jump":
        return (m.get("flight_time_s") or 0.0) >= 0.1 and bool(m.get("landed"))
    return True


# ----------------------------------------------------------------- the campaign's plan
def parse_sample(items) -> dict:
    """``["mass-scale=0.9:1.1", "push-time=1"]`` → ``{"mass-scale": (0.9, 1.1), "push-time": (1.0, 1.0)}``."""
    out = {}
    for item in items or []:
        name, sep, rng = str(item).partition("=")
        try:
            if not sep or not name:
                raise ValueError
            lo, _, hi = rng.partition(":")
            lo = float(lo)
            hi = float(hi) if hi else lo
        except ValueError:
            raise WbcError(f"bad --sample {item!r}: expected NAME=LO:HI or NAME=VALUE, e.g. mass-scale=0.9:1.1") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise WbcError(f"bad --sample {item!r}: need finite LO <= HI")
        if name in out:
            raise WbcError(f"--sample {name} given twice")
        out[name] = (lo, hi)
    return out


def plan_runs(seed: int, n: int, sample: dict, integers=()) -> list[dict]:
    """Each run's seed and sampled values, drawn in run order from ``default_rng(seed)``; the
    names in ``integers`` (integer options, e.g. ``steps``) uniform over the integers of [LO, HI]."""
    rng = np.random.default_rng(seed)
    runs = []

    def draw(k, lo, hi):
        if k in integers:
            return int(rng.integers(math.ceil(lo), math.floor(hi) + 1))
        return float(rng.uniform(lo, hi)) if hi > lo else float(lo)

    for i in range(n):
        run_seed = int(rng.integers(0, 2**31 - 1))
        params = {k: draw(k, lo, hi) for k, (lo, hi) in sample.items()}
        runs.append({"index": i, "seed": run_seed, "params": params})
    return runs


def run_argv(behaviour: str, passthrough: list, robot: str, seed: int, params: dict) -> list[str]:
    """The command line (after ``python -m sims``) of one run."""
    argv = [behaviour, *passthrough]
    given = {x.split("=", 1)[0] for x in passthrough}
    for flags, add in RUN_DEFAULTS:
        if not given & set(flags):
            argv.append(add)
    argv += ["--seed", str(seed)]
    p = dict(params)
    com = [p.pop(f"com-offset-{a}", None) for a in "xyz"]
    if any(c is not None for c in com):
        argv.append("--com-offset=" + ",".join(repr(c or 0.0) for c in com))
    if "state-noise" in p:
        k = p.pop("state-noise")
        argv.append("--state-noise=" + ",".join(repr(k * s) for s in REAL_SENSORS))
    push = {k: p.pop(k) for k in list(p) if k.startswith("push-")}
    if "push-impulse" in push:
        from .perturb import push_spec

        v = {**PUSH_DEFAULTS, **push}
        spec = push_spec(TORSO_LINK.get(robot, "torso_link"), v["push-impulse"], v["push-direction"], v["push-duration"],
                         v["push-time"])
        argv.append("--push=" + f"{spec.link}:{','.join(repr(float(f)) for f in spec.force)}:{spec.duration!r}:{spec.start!r}")
    elif push:
        raise WbcError(f"--sample {', '.join(push)} without push-impulse: a push needs its impulse")
    for name, val in p.items():
        argv.append(f"--{name}={val!r}")
    return argv


def execute_run(argv: list, out: str | None = None) -> dict:
    """One run (in a Ray worker, or in this process): its compact metrics, or its error."""
    t0 = time.perf_counter()
    exit_seeds = os.environ.get(EXIT_SEEDS_ENV)
    if exit_seeds and "--seed" in argv and argv[list(argv).index("--seed") + 1] in exit_seeds.split(","):
        os._exit(70)
    try:
        from .cli import build_parser, run_once

        args = build_parser().parse_args(list(argv) + (["--out", out] if out else []))
        m = run_once(args)
        return {"status": "done", "metrics": {k: v for k, v in m.items() if k not in DROP_KEYS},
                "wall_s": time.perf_counter() - t0, "niceness": os.nice(0)}
    except (Exception, SystemExit) as exc:  # argparse exits; anything a run raises is its outcome
        return {"status": "error", "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=12),
                "wall_s": time.perf_counter() - t0}


# ----------------------------------------------------------------- command line
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sims campaign", allow_abbrev=False,
                                description="Monte Carlo runs of a behaviour over sampled perturbations, on Ray. "
                                            "Options not listed here are the behaviour's and go to every run.",
                                epilog="sampled names: " + ", ".join(PARAMETERS) + ", or a numeric option of the behaviour")
    p.add_argument("behaviour", help="stand, walk, jump, ladder, window")
    p.add_argument("--runs", type=int, required=True, help="number of runs")
    p.add_argument("--sample", nargs="+", default=[], metavar="NAME=LO:HI", help="uniformly sampled parameters")
    p.add_argument("--seed", type=int, default=0, help="the campaign's seed (each run's seed is drawn from it)")
    p.add_argument("--success", choices=sorted(SUCCESS), default=None,
                   help="what a successful run is (default: jump for jump, no-fall otherwise)")
    p.add_argument("--workers", type=int, default=None, help="parallel runs on the local Ray (default: the CPUs)")
    p.add_argument("--address", default=None, help="an existing Ray cluster, e.g. ray://HOST:10001 (default: a local one)")
    p.add_argument("--ship-code", action="store_true",
                   help="send this toolbox's packages to the cluster's workers (Ray py_modules)")
    p.add_argument("--serial", action="store_true", help="no Ray: the runs one after another in this process")
    p.add_argument("--resume", action="store_true", help="keep the runs already recorded in --out/campaign.json")
    p.add_argument("--keep-runs", action="store_true", help="each run's own outputs (log, metrics, plots) in --out/runs/NNNN")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    return p


def main(argv) -> int:
    args, passthrough = build_parser().parse_known_args(argv)
    try:
        result = run_campaign(args, passthrough)
    except WbcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted: the finished runs are in {args.out}/campaign.json (--resume continues)", file=sys.stderr)
        return 130
    s = {k: v for k, v in result["summary"].items() if k not in ("success_by_bin", "push_map")}
    print(json.dumps(s, indent=2))
    print(f"outputs in {args.out}/", file=sys.stderr)
    return 0


def push_map_main(argv, sweep_args) -> int:
    """``push-sweep`` (campaign mode): stand under one torso push of impulse uniform in [0,
    --impulse-max] N·s, direction uniform, at 1 s for --push-duration s; push-sweep's
    criterion (feet flat); the behaviour's flags pass through."""
    own_value = {"--mode", "--runs", "--impulse-max", "--workers", "--address", "--directions", "--push-duration", "--out"}
    rest, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        name = a.split("=", 1)[0]
        if name in own_value:
            skip = "=" not in a
            continue
        if name in ("--resume", "--serial"):
            continue
        rest.append(a)
    if not any(a.split("=", 1)[0] == "--duration" for a in rest):  # push-sweep's own default (4 s)
        rest += ["--duration", repr(sweep_args.duration)]
    if sweep_args.out is None:
        print("error: push-sweep's campaign mode needs --out", file=sys.stderr)
        return 2
    camp = ["stand", "--runs", str(sweep_args.runs), "--success", "feet-flat", "--out", str(sweep_args.out),
            "--sample", f"push-impulse=0:{sweep_args.impulse_max!r}", "push-direction=0:360", "push-time=1.0",
            f"push-duration={sweep_args.push_duration!r}"]
    if sweep_args.workers is not None:
        camp += ["--workers", str(sweep_args.workers)]
    if sweep_args.address is not None:
        camp += ["--address", sweep_args.address]
    camp += [f for f, on in (("--resume", sweep_args.resume), ("--serial", sweep_args.serial)) if on]
    return main(camp + rest)


# ----------------------------------------------------------------- running
def _spec(args, passthrough, sample) -> dict:
    return {"behaviour": args.behaviour, "behaviour_args": list(passthrough), "sample": {k: list(v) for k, v in sample.items()},
            "seed": args.seed, "success": args.success}


def _check_runs(args, passthrough, sample) -> tuple[str, set]:
    """Parse one run's command line up front: a typo fails here, not in every worker. Returns
    the robot's name and the sampled names that are integer options."""
    from .behaviours import BEHAVIOURS
    from .cli import build_parser
    from .perturb import Perturbations

    if args.behaviour not in BEHAVIOURS:
        raise WbcError(f"unknown behaviour {args.behaviour!r}: one of {', '.join(BEHAVIOURS)}")
    if args.runs < 1:
        raise WbcError(f"--runs must be >= 1, got {args.runs}")
    parser = build_parser()
    known = {a.split("=", 1)[0] for a in passthrough if a.startswith("--")}
    integers = set()
    for name, (lo, hi) in sample.items():
        if name not in PARAMETERS:
            opt = f"--{name}"
            sub = parser._subparsers._group_actions[0].choices[args.behaviour]
            if opt not in sub._option_string_actions:
                raise WbcError(f"--sample {name}: neither a perturbation ({', '.join(PARAMETERS)}) "
                               f"nor an option of {args.behaviour}")
            if opt in known:
                raise WbcError(f"--sample {name} and {opt} both given")
            if sub._option_string_actions[opt].type is int:
                if math.floor(hi) < math.ceil(lo):
                    raise WbcError(f"--sample {name}={lo}:{hi}: no integer in the range")
                integers.add(name)
    probe = run_argv(args.behaviour, passthrough, "talos", 0,
                     {k: (math.ceil(lo) if k in integers else 0.5 * (lo + hi)) for k, (lo, hi) in sample.items()})
    try:
        ns = parser.parse_args(probe)
    except SystemExit:
        raise WbcError(f"the runs' command line does not parse: python -m sims {' '.join(probe)}") from None
    Perturbations.from_args(ns)
    return ns.robot, integers


def _init_ray(args):
    try:
        import ray
    except ImportError:
        raise WbcError("the campaign runs on Ray, which is not installed: pip install .[distributed] "
                       "(or pip install 'ray[default]'); --serial runs without it") from None
    root = str(Path(__file__).resolve().parent.parent)
    if args.address:
        env = {}
        if args.ship_code:
            env["py_modules"] = [str(Path(root) / m) for m in ("wbc", "tasks", "contacts", "sims")]
        ray.init(address=args.address, runtime_env=env or None, log_to_driver=False)
    else:
        workers = args.workers or os.cpu_count() or 1
        # Ray starts its workers 15 nice levels below the driver; a local campaign's runs are the
        # command's own work and run at its priority (``nice``) unless RAY_worker_niceness says otherwise
        os.environ.setdefault("RAY_worker_niceness", "0")
        # the workers import this toolbox from the same tree as the driver
        path = os.pathsep.join([root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
        ray.init(address="local", num_cpus=workers, include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": {"PYTHONPATH": path}})
    return ray


def _write_json(path: Path, data) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_json_default))
    os.replace(tmp, path)




def run_campaign(args, passthrough) -> dict:
    """Plan, run (resuming if asked), record and report a campaign; returns campaign.json's content."""
    sample = parse_sample(args.sample)
    if args.success is None:
        args.success = "jump" if args.behaviour == "jump" else "no-fall"
    if args.workers is not None and args.workers < 1:
        raise WbcError(f"--workers must be >= 1, got {args.workers}")
    robot, integers = _check_runs(args, passthrough, sample)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "campaign.json"
    spec = _spec(args, passthrough, sample)
    plan = plan_runs(args.seed, args.runs, sample, integers)
    records = _recorded_runs(args, path, spec)
    for r in plan:
        r["argv"] = run_argv(args.behaviour, passthrough, robot, r["seed"], r["params"])
        r["command"] = "python -m sims " + " ".join(r["argv"])
    todo = [r for r in plan if r["index"] not in records]
    data = {"spec": spec, "success_criterion": SUCCESS[args.success], "runs": []}
    book = _Bookkeeper(args, out, path, data, records, todo)
    book.say(f"[campaign] {args.behaviour}: {args.runs} runs, {len(records)} already recorded, {len(todo)} to run "
             f"({'serial' if args.serial else 'Ray ' + (args.address or f'local, {args.workers or os.cpu_count()} workers')})")
    book.t0 = time.perf_counter()
    try:
        if args.serial or not todo:
            for run in todo:
                book.finish(run, execute_run(run["argv"], book.run_dir(run)))
        else:
            ray = _init_ray(args)
            book.t0 = time.perf_counter()  # the ETA from the runs' pace, Ray's start left out
            try:
                run_on_ray(ray, todo, book.run_dir, book.finish)
            finally:
                ray.shutdown()
    finally:
        book.save()
        book.log.close()
    data["wall_s"] = time.perf_counter() - book.t0
    from .campaign_report import write_reports

    data["summary"].update(write_reports(data, out))
    data["summary"]["wall_s_this_session"] = data["wall_s"]
    _write_json(path, data)
    with open(out / "metrics.json", "w") as fh:
        json.dump(data["summary"], fh, indent=2, default=_json_default)
    return data


def _recorded_runs(args, path: Path, spec: dict) -> dict[int, dict]:
    """The runs kept from an earlier session's ``campaign.json`` (done or error, within --runs),
    by index; an error if the file exists without --resume or is another campaign's."""
    if not path.exists():
        return {}
    old = json.loads(path.read_text())
    if not args.resume:
        raise WbcError(f"{path} exists: --resume to continue that campaign, or another --out")
    if old.get("spec") != spec:
        diff = [k for k in spec if old.get("spec", {}).get(k) != spec[k]]
        raise WbcError(f"--resume: {path} is another campaign (it differs in {', '.join(diff)})")
    return {r["index"]: r for r in old["runs"] if r.get("status") in ("done", "error") and r["index"] < args.runs}


class _Bookkeeper:
    """The campaign's records, progress lines (stderr and ``campaign.log``) and saves of ``campaign.json``."""

    def __init__(self, args, out: Path, path: Path, data: dict, records: dict, todo: list):
        self.args, self.out, self.path, self.data = args, out, path, data
        self.records, self.todo = records, todo
        self.log = open(out / "campaign.log", "a")
        self.t0 = time.perf_counter()
        self.done_now = 0
        self.last_save = 0.0

    def say(self, msg: str) -> None:
        """Print a progress line and append it to the log."""
        print(msg, file=sys.stderr, flush=True)
        self.log.write(msg + "\n")
        self.log.flush()

    def save(self) -> None:
        """Write the records so far and their summary to ``campaign.json``."""
        self.data["runs"] = [self.records[i] for i in sorted(self.records)]
        self.data["summary"] = summarize(self.data["runs"], self.args.runs)
        _write_json(self.path, self.data)

    def run_dir(self, run):
        """The run's own output folder (with --keep-runs), else None."""
        return str(self.out / "runs" / f"{run['index']:04d}") if self.args.keep_runs else None

    def finish(self, run, result) -> None:
        """Record one run's result with its success, report the progress and ETA, save at most every 2 s."""
        args, records = self.args, self.records
        rec = {k: run[k] for k in ("index", "seed", "params", "command")}
        rec.update(result)
        if rec["status"] == "done":
            rec["success"] = succeeded(args.success, rec["metrics"])
        else:
            rec["success"] = False
        records[run["index"]] = rec
        self.done_now += 1
        finished = [r for r in records.values() if r["status"] == "done"]
        ok = sum(r["success"] for r in finished)
        bad = len(records) - len(finished)
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / self.done_now * (len(self.todo) - self.done_now)
        self.say(f"[campaign] {len(records)}/{args.runs} runs, success {ok}/{len(finished)}"
                 f"{f' ({100 * ok / len(finished):.0f} %)' if finished else ''}{f', {bad} errors' if bad else ''}, "
                 f"run {run['index']}: {rec['status'] if rec['status'] != 'done' else ('ok' if rec['success'] else 'failed')}"
                 f" in {rec.get('wall_s', 0.0):.1f} s, ETA {eta:.0f} s")
        if rec["status"] != "done":
            self.say(f"           run {run['index']}: {rec.get('error')}")
        if time.perf_counter() - self.last_save > 2.0 or self.done_now == len(self.todo):
            self.save()
            self.last_save = time.perf_counter()


def run_on_ray(ray, todo: list, run_dir, finish) -> None:
    """Submit every run as a one-CPU Ray task (no retry: a run is its outcome) and hand each
    result to ``finish(run, result)`` as it arrives; a task whose worker died is a ``crashed``
    result, the others go on."""
    remote = ray.remote(num_cpus=1, max_retries=0)(execute_run)
    pending = {remote.remote(run["argv"], run_dir(run)): run for run in todo}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            run = pending.pop(ref)
            try:
                result = ray.get(ref)
            except Exception as exc:  # the worker died (or Ray lost it): recorded, never lost
                result = {"status": "crashed", "error": f"{type(exc).__name__}: {str(exc)[:2000]}"}
            finish(run, result)


def summarize(runs: list, n_planned: int) -> dict:
    done = [r for r in runs if r["status"] == "done"]
    ok = sum(r["success"] for r in done)
    return {"runs_planned": n_planned, "runs_recorded": len(runs), "runs_done": len(done),
            "runs_error": sum(r["status"] == "error" for r in runs), "runs_crashed": sum(r["status"] == "crashed" for r in runs),
            "successes": ok, "success_rate": ok / len(done) if done else None,
            "run_wall_s_median": float(np.median([r["wall_s"] for r in done])) if done else None}
