"""A run's control steps replayed without the plant: the controller's cost back to back.

In the control loop every step follows a PyBullet step (and the behaviour's and the
logger's work), which evicts the controller's data from the CPU caches. The benchmark
(``python -m sims.bench``), like the peers' figures the control-step bound (``sims.bench.CONTROL_STEP_BOUND_US``) comes from, runs
steps back to back. To compare like with like the runner records what the behaviour asks
the plant (:class:`RecordingPlant`), and afterwards a fresh behaviour, built the same way,
receives the run's own (t, q, v) and the recorded answers in order (:class:`ReplayPlant`);
its controller's ``compute`` is timed exactly as in the loop, with nothing in between. The
behaviour's decisions (contact switches, task changes) are the run's, so the controller
solves the run's own problems: ``replay_torque_difference_nm`` in ``metrics.json`` gives the
median, 99th percentile and largest per-step difference from the run's torques (``log.npz``:
``replay_dtau``): 0 or round-off at most steps; ProxSuite's solutions differ between two solver
objects in the last digits, and where such a difference moves a constraint across the
active-set detection threshold the two runs take different exact paths for a while (measured:
up to ~1 N·m at the worst step of a 10-step walk).

Only behaviours that use the plant through method calls in ``setup_scene`` and ``update``
can be replayed (``Behaviour.replay_timing``); attributes are read through at recording
time and not recorded, and a replay that asks for something the run did not record stops
with an error naming it.
"""

from __future__ import annotations

import gc
import sys
from collections import defaultdict, deque

import numpy as np

from wbc.exceptions import WbcError


class RecordingPlant:
    """Forwards everything to ``plant`` and records the result of every method call, per
    method name, in call order (the answers :class:`ReplayPlant` gives back)."""

    def __init__(self, plant):
        object.__setattr__(self, "_plant", plant)
        object.__setattr__(self, "answers", defaultdict(list))

    def __setattr__(self, name, value):  # e.g. a behaviour replacing plant.render: the plant's
        setattr(self._plant, name, value)

    def __getattr__(self, name):
        attr = getattr(self._plant, name)
        if not callable(attr):
            return attr
        answers = self.answers[name]

        def call(*args, **kwargs):
            out = attr(*args, **kwargs)
            answers.append(out.copy() if isinstance(out, np.ndarray) else out)
            return out

        return call


class ReplayPlant:
    """Answers each method call with the next recorded result of that method."""

    def __init__(self, answers: dict[str, list]):
        self._answers = {name: deque(vals) for name, vals in answers.items()}

    def __getattr__(self, name):
        queue = self._answers.get(name)
        if queue is None:
            raise WbcError(f"replay: the behaviour asked the plant for {name!r}, which the run did not record")

        def call(*args, **kwargs):
            if not queue:
                raise WbcError(f"replay: the behaviour called plant.{name} more often than in the run")
            return queue.popleft()

        return call


def replay_controller_times(behaviour, t, q, v, answers, tau=None, quiet: bool = False):
    """(times, dtau): the controller's ``compute`` time (µs, ``status.timings_us["total"]``
    as in the run's log) of each recorded step (t, q, v), back to back, and per step the
    largest difference between the replayed torque and the run's ``tau`` (N·m; None without
    ``tau``): 0 or round-off at most steps when the replay solved the run's own problems (see
    the module docstring; a different task or contact set would differ by far more, on every
    step after it).

    ``behaviour``: a fresh behaviour built like the run's; ``answers``: the run's
    :attr:`RecordingPlant.answers` (scene set-up included)."""
    plant = ReplayPlant(answers)
    behaviour.initial_state()
    behaviour.setup_scene(plant)
    ctrl = behaviour.controller
    out = np.empty(len(t))
    dtau = np.zeros(len(t)) if tau is not None else None
    if not quiet:
        print(f"  [{behaviour.name}] replaying {len(t)} control steps without the plant (controller time back to back)",
              file=sys.stderr, flush=True)
    gc.collect()
    gc.freeze()  # as in the run's loop: no full collection inside a step
    try:
        for i in range(len(t)):
            behaviour.update(float(t[i]), q[i], v[i], plant)
            res = ctrl.compute(q[i], v[i])
            out[i] = res.status.timings_us.get("total", np.nan)  # as the run's ctrl_us
            if dtau is not None:
                dtau[i] = np.max(np.abs(res.tau - tau[i]))
    finally:
        gc.unfreeze()
    return out, dtau
