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

from collections import defaultdict

import numpy as np

from wbc.solvers import DIRECT_STATUSES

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
        self._res_keys: dict[str, str] = {}  # task name -> its residual's log key
        self._masks = None
        self.meta: dict = {}  # saved as the JSON ``meta`` key (the runner fills it after the run)

    def record(self, t, q, v, res, plant, beh) -> None:
        robot = beh.robot
        r = self.rows
        r["t"].append(t)
        r["q"].append(q.copy())
        r["v"].append(v.copy())
        r["tau"].append(res.tau.copy())
        r["com"].append(robot.com.copy())
        r["com_ref"].append(beh.com_reference())
        st = res.status
        r["qp_ok"].append(bool(st.ok))
        r["fallback"].append(bool(st.fallback))
        r["relaxed"].append(bool(st.relaxed))
        r["qp_direct"].append(st.qp_status in DIRECT_STATUSES)
        r["ctrl_us"].append(st.timings_us.get("total", np.nan))
        residuals = self._residuals_now(st)
        if st.fallback:
            self.failures.append((float(t), st.message))
        active = {c.frame: c for c in beh.controller.contacts}
        for name, frame, fid, keys in self._tracked(beh, robot):
            M = robot.data.oMf[fid]
            r[keys[0]].append(M.translation.copy())
            r[keys[1]].append(M.rotation.copy())
            c = active.get(frame)
            r[keys[2]].append(c is not None)
            r[keys[3]].append(c.activation if c is not None else 0.0)
            pred = np.zeros(6)
            if c is not None:
                pred[getattr(c, "_row_index", None) or list(c.rows)] = res.forces[c.name]
            r[keys[4]].append(pred)
        # the measured wrenches are computed by finish() from this step's raw contact points
        # (the plant's fresh arrays, kept by reference): no wrench arithmetic in the loop
        self._snapshots.append(plant.contact_snapshot())
        if self._masks is None:
            self._masks = [plant.link_mask(frame) for _, frame, _, _ in self._tracked_rows]
            self._body = plant.body
        keys = self._res_keys
        for name, val in residuals.items():
            key = keys.get(name)
            if key is None:
                self.task_names.append(name)
                key = keys[name] = f"res/{name}"
                r[key].extend([np.nan] * (len(r["t"]) - 1))
            r[key].append(val)
        if len(residuals) != len(keys):
            for name, key in keys.items():
                if name not in residuals:
                    r[key].append(np.nan)
        for key, val in beh.extra_log(t).items():
            r[key].append(np.asarray(val, dtype=float))

    def _residuals_now(self, st) -> dict:
        """The step's task residuals; its smallest contact margin is kept for :meth:`finish`.

        A status from :func:`wbc.result.fast_report` holds its diagnostics pending: the margins
        need only the step's force blocks and bounds (copies, kept here and evaluated after the
        run, the same function on the same numbers), the residuals the step's problem (evaluated
        now). The status is left pending as it was, so a later reader still gets its values. A
        status in any other form is read directly."""
        pend = getattr(st, "_pending", None)
        if isinstance(pend, tuple) and len(pend) == 3:
            st._pending = (pend[0], pend[1], ())  # residuals only
            residuals = dict(st.task_residuals)
            st._pending = pend
            self.rows["min_margin"].append(pend[2])
        else:
            residuals = st.task_residuals
            self.rows["min_margin"].append(st.min_contact_margin())
        return residuals

    def _min_margins(self) -> None:
        """``min_margin``: per step, the smallest contact margin but friction use (as
        ``ControlStatus.min_contact_margin``), from the blocks :meth:`_residuals_now` kept."""
        from wbc.result import contact_margins

        out = []
        for m in self.rows["min_margin"]:
            if isinstance(m, list):
                vals = [v for c, blk, consts, bounds in m
                        for k, v in (contact_margins(c, blk, consts, bounds) if consts is not None else bounds).items()
                        if k != "friction_use"]
                m = min(vals) if vals else float("inf")
            out.append(m)
        self.rows["min_margin"] = out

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

    def _measured_wrenches(self) -> None:
        """``<contact>/f_meas``: per step, the plant's contact points on each tracked frame's
        rigid body summed into a wrench at the frame (its logged pos/rot), robot on the
        environment (the plant reports forces ON the robot: sign flipped, the paper's)."""
        from .plant import parse_contact_points, wrench_at

        r = self.rows
        if not self._snapshots or self._masks is None:
            return
        # parsed arrays (5-tuple of arrays), or PyBullet's raw tuples to parse now
        parsed = [s if len(s) == 5 and isinstance(s[0], np.ndarray) else parse_contact_points(s, self._body)
                  for s in self._snapshots]
        for (name, _, _, keys), mask in zip(self._tracked_rows, self._masks):
            pos, rot = r[keys[0]], r[keys[1]]
            r[keys[5]] = [-wrench_at(P, F, mask[li + 1], p, R) for (li, P, _, _, F), p, R in zip(parsed, pos, rot)]
        self._snapshots = []

    def finish(self) -> None:
        self._measured_wrenches()
        self._min_margins()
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
