"""The control loop shared by every behaviour: plant ↔ controller at a fixed rate, a log,
metrics, plots and (on request) a video in one output folder.

A behaviour (see :class:`sims.behaviours.base.Behaviour`) owns the controller and its tasks
and updates references and contacts at each control step; the runner owns time, the
plant, pushes, logging and the outputs.
"""

from __future__ import annotations

import gc
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wbc.exceptions import WbcError

from .log import RunLog
from .perturb import Perturbations
from .perturb import apply as apply_perturbations
from .plants import make_plant
from .replay import RecordingPlant, replay_controller_times


@dataclass
class PushSpec:
    """``LINK:FX,FY,FZ:DURATION:START`` — newtons in the world frame, seconds."""

    link: str
    force: np.ndarray
    duration: float
    start: float

    @classmethod
    def parse(cls, text: str) -> "PushSpec":
        try:
            link, f, dur, start = text.split(":")
            force = np.array([float(x) for x in f.split(",")])
            if force.shape != (3,):
                raise ValueError
            return cls(link, force, float(dur), float(start))
        except ValueError:
            raise WbcError(f"bad push {text!r}: expected LINK:FX,FY,FZ:DURATION:START, "
                           "e.g. torso_2_link:150,0,0:0.1:1.0") from None


@dataclass
class RunConfig:
    duration: float = 5.0
    dt: float = 1e-3  # plant step
    control_period: int = 1  # control every N plant steps (1 kHz by default)
    pushes: list = field(default_factory=list)
    seed: int = 0
    video: bool = False
    video_fps: int = 30
    video_size: tuple = (320, 240)
    gui: bool = False
    realtime: bool = False
    out: Path | None = None
    quiet: bool = False
    stop_on_fall: bool = True
    #: a function returning a fresh behaviour built like the run's: after the run, the control
    #: steps are replayed back to back without the plant (:mod:`sims.replay`), for the
    #: controller's cost in the benchmark's conditions (metrics ``controller_time_replayed_us``)
    replay_factory: object = None
    #: time the benchmark's case (a) just before and just after the loop
    #: (:class:`sims.bench.controllers.CaseABaseline`; metrics ``benchmark_case_a_us`` and the controller
    #: times' ratios to it)
    baseline: bool = False
    #: how the plant differs from the controller's model (:mod:`sims.perturb`; None: nominal)
    perturbations: Perturbations | None = None
    #: the physics engine (:func:`sims.plants.make_plant`): "pybullet" or "mujoco"
    plant: str = "pybullet"


class Runner:
    """Run ``behaviour`` in a fresh plant (``config.plant``) for ``config.duration`` seconds."""

    def __init__(self, behaviour, config: RunConfig):
        self.behaviour = behaviour
        self.config = config
        self.robot = behaviour.robot
        self.plant = make_plant(config.plant, self.robot, dt=config.dt, gui=config.gui, seed=config.seed,
                                ground_friction=behaviour.ground_friction)
        # every random choice of the run comes from this one generator (sims.perturb)
        self.rng = np.random.default_rng(config.seed)
        self.plant.rng = self.rng
        self.perturbations = config.perturbations if config.perturbations is not None else Perturbations()
        self.plant, self.random_pushes = apply_perturbations(self.plant, self.perturbations, behaviour, self.rng,
                                                             config.duration)

    def run(self) -> dict:
        """Run the loop and return the behaviour's metrics (also written to ``config.out``)."""
        cfg, plant, beh = self.config, self.plant, self.behaviour
        beh_plant = self._prepare()
        baseline = before = None
        if cfg.baseline:
            from .bench.controllers import CaseABaseline

            baseline = CaseABaseline()
            before = baseline.measure()
        n_steps = int(round(cfg.duration / cfg.dt))
        log = RunLog(beh, n_steps // cfg.control_period + 1)
        recorder = None
        if cfg.video and cfg.out is not None:
            from .video import VideoRecorder

            recorder = VideoRecorder(str(Path(cfg.out) / "video.mp4"), fps=cfg.video_fps)
        # everything built so far lives for the whole run: out of the collector's way, so a
        # full collection (tens of ms over PyBullet's and Pinocchio's objects) cannot land
        # inside a control step
        gc.collect()
        gc.freeze()
        fell_at, wall, loop = self._loop(n_steps, log, beh_plant, recorder)
        gc.unfreeze()
        after = baseline.measure() if baseline is not None else None
        log.finish()
        beh.finish_log(log)
        self.log = log
        if cfg.replay_factory is not None and len(log.data["t"]):
            self._replay(log, beh_plant)
        metrics = self._metrics(log, fell_at, wall, loop, before, after)
        if recorder is not None:
            recorder.close()
        if cfg.out is not None:
            self.write(log, metrics)
        plant.close()
        return metrics

    def _prepare(self):
        """Reset the plant to the behaviour's initial state, build its scene, schedule the pushes;
        return the plant the behaviour sees (a recording one when the run is replayed)."""
        cfg, plant, beh = self.config, self.plant, self.behaviour
        beh.controller_dt = cfg.dt * cfg.control_period
        q0, v0 = beh.initial_state()
        plant.reset(q0, v0)
        beh_plant = plant if cfg.replay_factory is None else RecordingPlant(plant)
        beh.setup_scene(beh_plant)
        for p in list(cfg.pushes) + self.random_pushes:
            plant.add_push(p.link, p.force, p.duration, p.start)
        if self.random_pushes:  # the behaviour's metrics see every push (stand: the return time)
            beh.pushes = list(getattr(beh, "pushes", None) or []) + self.random_pushes
        return beh_plant

    def _loop(self, n_steps, log, beh_plant, recorder):
        """Step plant and controller ``n_steps`` times; return the fall time (or None), the wall
        time and the seconds spent in state read, behaviour, controller, logging, plant step."""
        cfg, plant, beh = self.config, self.plant, self.behaviour
        frame_every = max(1, int(round(1.0 / (cfg.video_fps * cfg.dt))))
        fell_at = None
        tau = None
        wall0 = time.perf_counter()
        next_report = 0.1
        pc = time.perf_counter
        # seconds in: state read, behaviour, controller, logging, plant step, and the model update the
        # behaviour did for the controller (in the behaviour's interval, counted in the controller's
        # own time as ``model_update_before``: moved from the one to its own part)
        # (Python floats: a NumPy in-place add costs more than the sums themselves)
        s_state = s_beh = s_ctrl = s_log = s_plant = s_model = 0.0
        for i in range(n_steps):
            t = i * cfg.dt
            if i % cfg.control_period == 0:
                t0 = pc()
                q, v = plant.state()
                t1 = pc()
                beh.update(t, q, v, beh_plant)
                t2 = pc()
                res = beh.controller.compute(q, v)
                t3 = pc()
                tau = res.tau
                if not math.isfinite(tau.dot(tau)) and not np.all(np.isfinite(tau)):  # never reached: controllers fall back first
                    raise WbcError(f"non-finite torque at t={t:.3f}s")
                log.record(t, q, v, res, plant, beh)
                if fell_at is None and beh.fallen(q, plant):
                    fell_at = t
                    if cfg.stop_on_fall:
                        break
                t4 = pc()
                model = res.status.timings_us.get("model_update_before", 0.0) * 1e-6
                s_state += t1 - t0
                s_beh += t2 - t1 - model
                s_ctrl += t3 - t2
                s_log += t4 - t3
                s_model += model
            t5 = pc()
            plant.step(tau)
            s_plant += pc() - t5
            if recorder is not None and i % frame_every == 0:
                recorder.add(plant.render(*cfg.video_size, target=beh.camera_target(plant)))
            if cfg.realtime:
                lag = (i + 1) * cfg.dt - (time.perf_counter() - wall0)
                if lag > 0:
                    time.sleep(lag)
            if not cfg.quiet and (i + 1) / n_steps >= next_report:
                elapsed = time.perf_counter() - wall0
                print(f"  [{beh.name}] t = {t + cfg.dt:5.2f} / {cfg.duration:.2f} s  ({100 * (i + 1) / n_steps:3.0f} %, "
                      f"{elapsed:5.1f} s wall)", file=sys.stderr, flush=True)
                next_report += 0.1
        return fell_at, time.perf_counter() - wall0, np.array([s_state, s_beh, s_ctrl, s_log, s_plant, s_model])

    def _replay(self, log, beh_plant) -> None:
        """Replay the logged control steps in a fresh behaviour without the plant (:mod:`sims.replay`)."""
        cfg, d = self.config, log.data
        fresh = cfg.replay_factory()
        fresh.controller_dt = self.behaviour.controller_dt
        d["ctrl_replay_us"], d["replay_dtau"] = replay_controller_times(
            fresh, d["t"], d["q"], d["v"], beh_plant.answers, tau=d["tau"], quiet=cfg.quiet)

    def _metrics(self, log, fell_at, wall, loop, before, after) -> dict:
        """The behaviour's metrics plus the plant, the replay's torque difference, the case (a)
        baseline (when measured), the loop's mean time per control step in each part and the perturbations."""
        metrics = self.behaviour.metrics(log, fell=fell_at is not None, fell_at=fell_at, wall_time=wall)
        metrics["plant"] = self.config.plant
        if "ctrl_replay_us" in log:
            dt = log["replay_dtau"]
            metrics["replay_torque_difference_nm"] = {"median": float(np.median(dt)), "p99": float(np.percentile(dt, 99)),
                                                      "max": float(dt.max())}
        if before is not None:
            metrics.update(_baseline_metrics(before, after, metrics))
        n_done = max(1, len(log.rows["t"]))
        # mean wall time per control step of each part of the loop (what the real-time factor is made of);
        # "model_update": the robot's update at the step's state, done by the behaviour before the
        # controller's call (the controller's step counts it, docs/benchmark.md), not in "behaviour"
        metrics["loop_time_us"] = {k: float(x / n_done * 1e6) for k, x in
                                   zip(("state", "behaviour", "controller", "logging", "plant_step", "model_update"), loop)}
        metrics["perturbations"] = self.perturbations.record()
        return metrics

    def write(self, log, metrics) -> None:
        out = Path(self.config.out)
        out.mkdir(parents=True, exist_ok=True)
        from .viewer.record import describe_run

        log.meta = describe_run(self.behaviour, self.plant, self.config, metrics)  # what a replay needs
        log.save(out / "log.npz")
        with open(out / "metrics.json", "w") as fh:
            json.dump(metrics, fh, indent=2, default=_json_default)
        try:
            self.behaviour.plots(log, out)
        except Exception as exc:  # a plot must never lose a run's data
            print(f"warning: plotting failed: {exc}", file=sys.stderr)


def _baseline_metrics(before: dict, after: dict, metrics: dict) -> dict:
    """``benchmark_case_a_us`` (before, after, their mean median) and each controller time's
    median over that mean: the machine's drift divided out."""
    base = 0.5 * (before["median_us"] + after["median_us"])
    out = {"benchmark_case_a_us": {"before": before, "after": after, "median": base},
           "controller_time_ratio_to_case_a": metrics["controller_time_us"]["median"] / base}
    if "controller_time_replayed_us" in metrics:
        out["controller_time_replayed_ratio_to_case_a"] = metrics["controller_time_replayed_us"]["median"] / base
    return out


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))
