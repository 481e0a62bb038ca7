"""Per-control-step log of a run, saved as one ``log.npz``.

Keys (N = number of control steps): ``t`` (N,), ``q`` (N, nq), ``v`` (N, nv), ``tau`` (N, k),
``com`` (N, 3), ``com_ref`` (N, 3), and for each tracked contact frame ``c`` (the behaviour's
``tracked_contacts``, e.g. both soles and hands):
``c/pos`` (N, 3) world position of the frame, ``c/rot`` (N, 3, 3), ``c/active`` (N,) whether
the controller uses the contact, ``c/f_pred`` (N, 6) predicted wrench [F; M] and
``c/f_meas`` (N, 6) wrench measured in the plant, both robot-on-environment (the paper's
sign: F_z < 0 when pressing) in the contact frame; ``c/activation`` (N,). The loop keeps the
plant's raw contact points of each step and :meth:`RunLog.finish` sums them into ``f_meas``
(the same numbers as ``plant.contact_wrench`` at that step, computed after the run so that
the control loop does no logging arithmetic it does not need).
Controller: ``qp_ok``, ``fallback``, ``relaxed``, ``qp_direct`` (N,) bools (``qp_direct``: the
QP's inactive-set optimum or its last active set answered the step, no back-end call), ``ctrl_us`` (N,) step time,
``min_margin`` (N,), ``res/<task>`` (N,) task residual norms. Behaviours add their own keys
through ``extra_log`` (e.g. ``ref/<name>``).

Saved with the arrays: ``format_version`` (0-d int, :data:`LOG_FORMAT_VERSION`) and ``meta``
(0-d str, JSON: the static scene, robot, pushes, footsteps, fall time, ... that a replay needs;
see :mod:`sims.viewer.record`). A log without them was written before the replay viewer.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

#: version of the ``log.npz`` layout: 2 adds ``format_version`` and ``meta``
LOG_FORMAT_VERSION = 2


class RunLog:
    def __init__(self, behaviour, capacity: int = 0):
        self.behaviour = behaviour
        self.rows: dict[str, list] = defaultdict(list)
        self.data: dict[str, np.ndarray] = {}
        self.contact_names = [name for name, _ in behaviour.tracked_contacts()]
        self.task_names: list[str] = []
        self.failures: list[tuple[float, str]] = []  # (t, status message) of failed steps
        self._snapshots: list = []  # per step, the plant's raw contact points (see finish)
        self._steps: list = []  # per step, what finish() turns into the controller's and contacts' keys
        self._masks = None
        self._robot = None
        self.meta: dict = {}  # saved as the JSON ``meta`` key (the runner fills it after the run)

    def record(self, t, q, v, res, plant, beh) -> None:
        """Keep the step: copies of the state, the torque and the CoM, the step's status
        fields, its contact layout and forces and its raw contact points; every derived key
        (frame placements, predicted and measured wrenches, task residuals, contact margins) is
        computed by :meth:`finish` from these, after the run."""
        robot = beh.robot
        r = self.rows
        if self._robot is None:
            self._start(beh, robot, plant)
        r["t"].append(t)
        r["q"].append(q.copy())
        r["v"].append(v.copy())
        r["tau"].append(res.tau.copy())
        r["com"].append(robot.com.copy())
        r["com_ref"].append(beh.com_reference())
        st = res.status
        if st.fallback:
            self.failures.append((float(t), st.message))
        # the frames' placements are recomputed from the logged q after the run when the robot's
        # model is at this step's state (the loop's own arrays); else they are read now
        at_q = robot.q is q
        placements = None if at_q else [(M.translation.copy(), M.rotation.copy())
                                         for M in (robot.data.oMf[fid] for _, _, fid, _ in self._tracked_rows)]
        contacts = beh.controller.contacts
        # (status, its pending residual rows, the contacts with their activations now, the step's forces: a fresh
        # dict of views into its f_c, kept by reference)
        self._steps.append((st.ok, st.fallback, st.relaxed, st.qp_status, st.timings_us.get("total", np.nan),
                            self._residual_rows(st), [(c, c.activation) for c in contacts], res.forces, placements))
        # the measured wrenches are computed by finish() from this step's raw contact points
        # (the plant's fresh arrays, kept by reference): no wrench arithmetic in the loop
        self._snapshots.append(plant.contact_snapshot())
        for key, val in beh.extra_log(t).items():
            # a float or a float64 array is stacked as is by finish(); anything else as floats now
            r[key].append(val if type(val) is float or (type(val) is np.ndarray and val.dtype == np.float64)
                          else np.asarray(val, dtype=float))

    def _start(self, beh, robot, plant) -> None:
        """At the first step: the tracked frames and the keys in their order (the controller's
        and contacts' keys are filled by :meth:`finish`)."""
        self._robot = robot
        self._tracked(beh, robot)
        self._masks = [plant.link_mask(frame) for _, frame, _, _ in self._tracked_rows]
        self._body = plant.body
        r = self.rows
        for key in ("t", "q", "v", "tau", "com", "com_ref", "qp_ok", "fallback", "relaxed", "qp_direct", "ctrl_us",
                    "min_margin"):
            r[key]
        for *_, keys in self._tracked_rows:
            for key in keys[:5]:
                r[key]
        self._own_keys = list(r)

    def _residual_rows(self, st):
        """The step's task residuals, pending: ``(e, tasks, offsets)`` with e = Y τ − r of the
        step's stacked task rows (one product; squared, summed per task and rooted by
        :meth:`finish`, the same operations as ``ControlStatus.task_residuals``), and its
        contact blocks for the smallest margin. A status from :func:`wbc.result.fast_report`
        holds its diagnostics pending (the step's problem, its force blocks and bounds); it is
        left pending as it was, so a later reader still gets its values. A status in any
        other form is read now: ``(residuals dict, None, smallest margin)``."""
        pend = getattr(st, "_pending", None)
        if isinstance(pend, tuple) and len(pend) == 3:
            tau, prob, blocks = pend
            tasks = prob.stacked_tasks
            if len(tasks) > 1:
                e = prob.Y_all @ tau
                e -= prob.r_all
            elif tasks:
                e = prob.Y_all @ tau - prob.r_all
            else:
                e = None
            return e, tasks, prob.task_offsets, blocks
        return dict(st.task_residuals), None, None, st.min_contact_margin()

    @staticmethod
    def _residuals(e, tasks, offsets) -> dict:
        """{task name: residual} from :meth:`_residual_rows`' pending rows (``ControlStatus._evaluate``)."""
        if tasks is None:
            return e
        if len(tasks) > 1:
            e *= e
            return {task.name: math.sqrt(x) for task, x in zip(tasks, np.add.reduceat(e, offsets).tolist())}
        if tasks:
            return {tasks[0].name: math.sqrt(float(e @ e))}
        return {}

    def _min_margin(self, m) -> float:
        """The smallest contact margin but friction use (as ``ControlStatus.min_contact_margin``),
        from the blocks :meth:`_residual_rows` kept."""
        from wbc.result import contact_margins

        if not isinstance(m, list):
            return m
        vals = [v for c, blk, consts, bounds in m
                for k, v in (contact_margins(c, blk, consts, bounds) if consts is not None else bounds).items()
                if k != "friction_use"]
        return min(vals) if vals else float("inf")

    def _tracked(self, beh, robot):
        """(name, frame, frame id, log keys) of the tracked contacts, resolved once per list."""
        tracked = tuple(beh.tracked_contacts())
        if getattr(self, "_tracked_for", None) != tracked:
            if getattr(self, "_tracked_for", None) is not None:
                raise ValueError(f"{beh.name}: tracked_contacts() changed during the run ({self._tracked_for} → {tracked}); "
                                 "the log needs one fixed list")
            self._tracked_rows = [(name, frame, robot.frame_id(frame),
                                   tuple(f"{name}/{k}" for k in ("pos", "rot", "active", "activation", "f_pred", "f_meas")))
                                  for name, frame in tracked]
            self._tracked_for = tracked
        return self._tracked_rows

    def _controller_keys(self) -> None:
        """The status keys, ``min_margin``, ``res/<task>`` and each tracked contact's ``pos``,
        ``rot`` (the frame's placement at the logged q: the same forward kinematics the robot's
        update did in the loop), ``active``, ``activation`` and ``f_pred`` from the kept steps."""
        import pinocchio as pin

        from wbc.solvers import DIRECT_STATUSES

        r, steps = self.rows, self._steps
        r["qp_ok"] = [bool(s[0]) for s in steps]
        r["fallback"] = [bool(s[1]) for s in steps]
        r["relaxed"] = [bool(s[2]) for s in steps]
        r["qp_direct"] = [s[3] in DIRECT_STATUSES for s in steps]
        r["ctrl_us"] = [s[4] for s in steps]
        r["min_margin"] = [self._min_margin(s[5][3]) for s in steps]
        n = len(steps)
        columns: dict[str, list] = {}
        later = []  # the tasks first met after the first step
        for i, s in enumerate(steps):
            e, tasks, offsets, _ = s[5]
            for name, val in self._residuals(e, tasks, offsets).items():
                col = columns.get(name)
                if col is None:
                    self.task_names.append(name)
                    col = columns[name] = [np.nan] * n
                    if i:
                        later.append(name)
                col[i] = val
        # the keys in the order the log has always had them: those of the first step (the
        # residuals before the behaviour's own keys), then the residuals of tasks added later
        extra = [k for k in r if k not in self._own_keys]
        ordered = {k: r[k] for k in self._own_keys}
        first = [name for name in self.task_names if name not in later]
        for name in first:
            ordered[f"res/{name}"] = columns[name]
        ordered.update((k, r[k]) for k in extra)
        for name in later:
            ordered[f"res/{name}"] = columns[name]
        self.rows = r = defaultdict(list, ordered)
        if not self._tracked_rows:
            return
        model = self._robot.model
        data = model.createData()
        placed = [([], []) for _ in self._tracked_rows]
        for q, s in zip(r["q"], steps):
            kept = s[8]
            if kept is None:
                pin.framesForwardKinematics(model, data, q)
                kept = [(data.oMf[fid].translation.copy(), data.oMf[fid].rotation.copy()) for _, _, fid, _ in self._tracked_rows]
            for (pos, rot), (p, R) in zip(placed, kept):
                pos.append(p)
                rot.append(R)
        for (name, frame, _, keys), (pos, rot) in zip(self._tracked_rows, placed):
            r[keys[0]], r[keys[1]] = pos, rot
            active, activation, pred = [], [], []
            for s in steps:
                c = a = None
                for ci, ai in s[6]:  # the last contact on the frame, as the controller's list has them
                    if ci.frame == frame:
                        c, a = ci, ai
                f = np.zeros(6)
                if c is not None:
                    f[getattr(c, "_row_index", None) or list(c.rows)] = s[7][c.name]
                active.append(c is not None)
                activation.append(a if c is not None else 0.0)
                pred.append(f)
            r[keys[2]], r[keys[3]], r[keys[4]] = active, activation, pred

    def _measured_wrenches(self) -> None:
        """``<contact>/f_meas``: per step, the plant's contact points on each tracked frame's
        rigid body summed into a wrench at the frame (its logged pos/rot), robot on the
        environment (the plant reports forces ON the robot: sign flipped, the paper's)."""
        from .plant import parse_contact_points_many, wrench_at

        r = self.rows
        if not self._snapshots or self._masks is None:
            return
        # parsed arrays (5-tuple of arrays), or PyBullet's raw tuples, parsed now all at once
        parsed = list(self._snapshots)
        raw = [i for i, s in enumerate(parsed) if not (len(s) == 5 and isinstance(s[0], np.ndarray))]
        for i, p in zip(raw, parse_contact_points_many([parsed[i] for i in raw], self._body)):
            parsed[i] = p
        for (name, _, _, keys), mask in zip(self._tracked_rows, self._masks):
            pos, rot = r[keys[0]], r[keys[1]]
            r[keys[5]] = [-wrench_at(P, F, mask[li + 1], p, R) for (li, P, _, _, F), p, R in zip(parsed, pos, rot)]
        self._snapshots = []

    def finish(self) -> None:
        if self._robot is not None:  # the tracked list is the one the run started with
            self._tracked(self.behaviour, self._robot)
        if self._steps:
            self._controller_keys()
        self._steps = []
        self._measured_wrenches()
        n = len(self.rows["t"])
        self.data = {}
        for k, vals in self.rows.items():
            if len(vals) == n:
                self.data[k] = np.asarray(vals)

    def __getitem__(self, key):
        return self.data[key]

    def __contains__(self, key):
        return key in self.data

    def keys(self):
        return self.data.keys()

    def save(self, path) -> None:
        import json

        np.savez_compressed(path, **self.data, format_version=np.array(LOG_FORMAT_VERSION),
                            meta=np.array(json.dumps(self.meta, allow_nan=True)))

    @staticmethod
    def load(path) -> dict:
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
