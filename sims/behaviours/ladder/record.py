"""What a climb records: per-step references, flags and raw plant data, turned into wrenches
and contact forces after the run (docs/ladder.md: logging)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..base import LOADED_N
from .metrics import hand_wrenches, unplanned_contact_forces
from .params import SIDES

_NAN3 = np.full(3, np.nan)
#: per side, the keys :meth:`ClimbRecording.extra_log` writes (built once: f-strings per step add up)
_KEYS = {s: (f"{s}_hand/active", f"{s}_hand/activation", f"{s}_hand/raw", f"{s}_hand/held", f"{s}_hand/f_pred",
             f"{s}_foot_rung", f"{s}_hand_rung", f"{s}_foot", f"{s}_hand") for s in SIDES}


class ClimbRecording:
    """The :class:`~sims.behaviours.ladder.Ladder`'s logging hooks (``extra_log``,
    ``finish_log``) and its queries of the plant's contacts with the ladder."""

    def extra_log(self, t) -> dict:
        """What the loop keeps per step: references, contact flags, the hands' predicted forces
        and, raw, the grasp constraints' states and the plant's contact points (kept by
        reference); :meth:`finish_log` turns them into wrenches and contact forces after the
        run. Every ``distance_every`` steps the plant's closest points between the ladder and
        the robot's links other than the planned hands and feet are sampled."""
        out = {"phase": float(self.phase_index)}
        if self.collisions is not None:  # the model's smallest distance this step (inf: none near)
            out["collision/model_distance"] = self.collisions.min_distance
        plant = self._plant
        if plant is not None:
            self._contact_log.append(plant.raw_contact_points())
            self._step_count += 1
            if self._step_count % self.distance_every == 1 or self.distance_every == 1:
                self._distance_log.append((len(self._contact_log) - 1, self._closest_distance(plant)))
        active = self.controller.contacts
        res = self.controller.last_result
        swing_ref = self.swing_ref
        for s, (k_active, k_activation, k_raw, k_held, k_pred, k_foot_rung, k_hand_rung, foot, hand) in _KEYS.items():
            c = self.hand_contacts[s]
            on = c in active
            out[k_active] = float(on)
            out[k_activation] = c.activation if on else 0.0
            raw = np.zeros(6)
            ids = self.grasp_ids[s]
            if plant is not None and ids:
                st = plant.constraint_state(ids[0])
                raw[:len(st)] = st
            out[k_raw] = raw
            out[k_held] = float(bool(ids))
            pred = np.zeros(6)
            if res is not None and on:
                pred[list(c.rows)] = res.forces[c.name]
            out[k_pred] = pred
            out[k_foot_rung] = float(self.foot_rung[s])
            out[k_hand_rung] = float(self.hand_rung[s])
            out["ref/" + foot] = swing_ref.get(foot, _NAN3)
            out["ref/" + hand] = swing_ref.get(hand, _NAN3)
        return out

    #: sample the plant's closest robot–ladder distance every this many control steps (a query
    #: costs ~5 ms: the robot's meshes against every rung and rail)
    distance_every = 500
    #: closest points are searched within this distance (m); farther counts as this
    distance_horizon = 0.15

    def _closest_distance(self, plant) -> float:
        """Smallest signed distance (m, < 0: penetrating) between the ladder's bodies and the
        robot's links other than the planned hands and feet, within ``distance_horizon``:
        PyBullet's ``getClosestPoints``, else the plant's ``closest_distance`` (MuJoCo:
        ``mj_geomDistance``), else NaN (not sampled)."""
        c = getattr(plant, "client", None)
        if c is None:
            fn = getattr(plant, "closest_distance", None)
            if fn is None:
                return float("nan")
            return float(fn(self._ladder_bodies, self._expected_links, self.distance_horizon))
        body, exp = plant.body, self._expected_links
        d = self.distance_horizon
        for b in self._ladder_bodies:
            for pt in c.getClosestPoints(bodyA=body, bodyB=b, distance=self.distance_horizon):
                if pt[3] not in exp and pt[8] < d:
                    d = pt[8]
        return float(d)

    def _index_links(self, plant) -> None:
        """The plant links a planned contact may touch the ladder with (every URDF link of the
        hands' subtrees and of the rigid bodies of the feet) and the ladder's bodies."""
        model = self.robot.model
        exp = set(self._hand_links_all)
        for side in SIDES:  # every URDF link welded to the ankle-roll joint: the foot
            jid = model.frames[self.robot.frame_id(self.robot.feet[side])].parentJoint
            exp.update(plant.link_index[f.name] for f in model.frames
                       if f.type == pin.FrameType.BODY and f.parentJoint == jid and f.name in plant.link_index)
        self._expected_links = exp
        self._ladder_bodies = list(self.ladder.body_ids())
        self._link_names = {i: n for n, i in plant.link_index.items()}

    def finish_log(self, log) -> None:
        """After the run: the hands' positions and measured wrenches (``<side>_hand/pos``,
        ``<side>_hand/f_meas``, robot on the rung in the grasp frame) from the logged
        configurations and grasp states; ``unplanned/force`` and ``unplanned/min_distance``
        (per step) from the plant's contact points; ``collision/distance`` sampled."""
        d = log.data
        n = len(d["t"])
        if n == 0:
            return
        model = self.robot.model
        data = model.createData()
        fids = {s: model.getFrameId(self.hand_frames[s]) for s in SIDES}
        pos = {s: np.zeros((n, 3)) for s in SIDES}
        rot = {s: np.zeros((n, 3, 3)) for s in SIDES}
        for i, q in enumerate(d["q"]):
            pin.framesForwardKinematics(model, data, q)
            for s in SIDES:
                M = data.oMf[fids[s]]
                pos[s][i] = M.translation
                rot[s][i] = M.rotation
        for s in SIDES:
            d[f"{s}_hand/pos"] = pos[s]
            held = d.get(f"{s}_hand/held", np.zeros(n)) > 0.5
            d[f"{s}_hand/f_meas"] = hand_wrenches(self.grasp_kind, d[f"{s}_hand/raw"], rot[s], held)
        snaps = self._contact_log[:n]
        if len(snaps) == n and hasattr(self, "_expected_links"):
            u = unplanned_contact_forces(snaps, self._ladder_bodies, self._expected_links, self._link_names, LOADED_N)
            d["unplanned/force"] = u["force"]
            d["unplanned/min_distance"] = u["min_distance"]
            t = d["t"]
            self.unplanned_links = {k: float(v) for k, v in u["links_max_n"].items()}
            self.unplanned_first = {k: round(float(t[i]), 3) for k, i in u["links_first_step"].items()}
        if self._distance_log:
            idx, dist = zip(*[(i, x) for i, x in self._distance_log if i < n])
            samples = np.full(n, np.nan)
            samples[list(idx)] = dist
            d["collision/distance"] = samples
        self._contact_log = []

    def feet_rungs_in_plant(self) -> dict:
        """{side: sorted rung indices its sole touches now} (0: the ground), from the plant."""
        plant = self._plant
        out = {}
        if plant is None or plant.closed:
            return out
        centres = np.array([self.ladder.rung_center(k) for k in range(1, self.ladder.n_rungs + 1)])
        for side in SIDES:
            rungs = set()
            for p, fn, _ in plant.contact_points(self.robot.feet[side]):
                if fn < LOADED_N / 5:
                    continue
                if p[2] < 0.01:
                    rungs.add(0)
                    continue
                d = np.linalg.norm((centres - p)[:, [0, 2]], axis=1)
                k = int(np.argmin(d))
                if d[k] < self.ladder.rung_radius + 0.02:
                    rungs.add(k + 1)
            out[side] = sorted(rungs)
        return out
