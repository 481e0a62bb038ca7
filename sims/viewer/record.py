"""What a run saves for its replay besides the per-step arrays: the ``meta`` record of
``log.npz`` (a JSON string, see :data:`sims.log.LOG_FORMAT_VERSION`).

Built once after the run from the behaviour, the plant and the run's configuration (nothing
here runs inside the control loop). World frame, metres, seconds, newtons; quaternions are
``(x, y, z, w)`` (Pinocchio's and PyBullet's order). Keys:

* ``behaviour``, ``robot`` (the robot's name), ``fell_at_s`` (None: no fall);
* ``robot_description`` (when the robot came from a description file, built-in or the user's):
  ``source`` (the file's path when the run was made) and ``toml`` (its text), so the replay
  rebuilds the robot the run had without the file, or the name meaning another robot
  (files the text names by a relative path are looked for beside ``source`` first, as
  :func:`wbc.robots.read_description` does);
* ``scene``: the plant's static bodies as PyBullet draws them, one dict per visual shape:
  ``kind`` ("box": ``size`` = full extents; "cylinder": ``radius``, ``length`` along its local
  z; "sphere": ``radius``; "ground": the plane z = 0), ``position``, ``quaternion``, ``rgba``;
* ``attachments``: shapes the plant added to robot links (the window's sponge): ``link``,
  ``sphere`` (radius) or ``box`` (half extents), ``xyz``/``rpy`` in the link frame, ``rgba``;
* ``frames``: operational frames the loader or the behaviour added to the model (not in the
  URDF): ``name``, ``parent_joint``, ``translation``, ``quaternion`` in the joint frame;
* ``contact_frames``: log contact name → frame (its ``<name>/f_pred`` and ``f_meas`` are in
  that frame's axes); ``contact_friction``: name → the surface's Coulomb coefficient;
  ``contact_models``: name → ``{"mu", "unilateral"}`` of the controller's contact on that
  frame (the cone the controller enforces; a bilateral grasp has none), when the behaviour
  holds one;
  ``foot_geometry``: sole frame → ``[lx, ly]`` (the rectangle's sides);
* ``pushes``: ``link``, ``force`` (world), ``start``, ``duration``;
* ``footsteps`` (walking behaviours): ``side``, ``position`` (sole centre), ``yaw``;
  ``swing_paths``: the pattern's planned swing-foot trajectories, ``side``, ``t`` (run time),
  ``pos`` (n, 3), sampled every :data:`SWING_SAMPLE_S`;
* ``events``: the behaviour's own event list when it keeps one (touch-downs, grasps).
"""

from __future__ import annotations

import numpy as np

#: sampling period of the planned swing paths [s]
SWING_SAMPLE_S = 0.01

_PB_GEOM = {2: "sphere", 3: "box", 4: "cylinder", 7: "capsule"}


def describe_run(beh, plant, config, metrics: dict) -> dict:
    """The ``meta`` record of a finished run (see the module docstring); a failure to
    describe it is a warning and an empty record (the viewer then names what is missing),
    never a lost run."""
    try:
        return _describe_run(beh, plant, config, metrics)
    except Exception as exc:  # noqa: BLE001 — the log and metrics are saved whatever happens here
        import warnings

        warnings.warn(f"the run's replay record (log.npz meta) could not be built: {exc!r}", stacklevel=2)
        return {}


def _describe_run(beh, plant, config, metrics: dict) -> dict:
    robot = beh.robot
    names = dict(beh.tracked_contacts())
    for side, frame in (getattr(beh, "hand_frames", None) or {}).items():  # contacts logged by extra_log
        names.setdefault(f"{side}_hand", frame)
    friction = {}
    for name in names:
        try:
            friction[name] = float(beh.contact_friction(name))
        except (KeyError, ValueError, AttributeError):  # a behaviour that knows no surface for this contact
            friction[name] = float(getattr(beh, "ground_friction", 1.0))
    meta = {
        "behaviour": beh.name,
        "robot": robot.name,
        "robot_description": description_record(robot),
        "fell_at_s": metrics.get("fell_at_s"),
        "scene": static_scene(plant),
        "attachments": [_jsonable(e) for e in getattr(plant, "extra_collisions", []) if e.get("rgba") is not None],
        "frames": added_frames(robot.model),
        "contact_frames": names,
        "contact_friction": friction,
        "contact_models": contact_models(beh, names),
        "foot_geometry": {f: [g.lx, g.ly] for f, g in robot.foot_geometry.items()},
        "pushes": [{"link": p.link, "force": np.asarray(p.force, float).tolist(), "start": float(p.start),
                    "duration": float(p.duration)} for p in (config.pushes or [])],
    }
    steps = getattr(beh, "footsteps", None)
    if steps:
        meta["footsteps"] = [{"side": s.side, "position": np.asarray(s.position, float).tolist(), "yaw": float(s.yaw)}
                             for s in steps]
    pattern = getattr(beh, "pattern", None)
    if pattern is not None and hasattr(pattern, "foot_pose") and hasattr(pattern, "phase"):
        meta["swing_paths"] = planned_swing_paths(pattern, float(getattr(beh, "t_walk", 0.0)))
    events = getattr(beh, "events", None) or getattr(beh, "touchdowns", None)
    if events:
        meta["events"] = [_jsonable(e) for e in events]
    return meta


def description_record(robot) -> dict | None:
    """``{"source", "toml"}``: the description file ``robot`` was loaded from and its text as
    read then (None: a robot built otherwise, e.g. :func:`wbc.load_urdf`, which the replay
    then loads by name)."""
    desc = getattr(robot, "description", None)
    source, text = getattr(desc, "source", None), getattr(desc, "text", None)
    if source is None or text is None:
        return None
    return {"source": str(source), "toml": text}


def contact_models(beh, names: dict) -> dict:
    """{log name: {"mu", "unilateral"}} from the behaviour's contact objects (its attributes
    and dicts of them: the controller holds only the active ones at the end of a run)."""
    found = {}

    def visit(obj):
        if hasattr(obj, "frame") and hasattr(obj, "mu") and hasattr(obj, "unilateral"):
            found.setdefault(obj.frame, obj)

    for value in list(vars(beh).values()) + list(getattr(beh.controller, "contacts", [])):
        if isinstance(value, dict):
            for v in value.values():
                visit(v)
        elif isinstance(value, (list, tuple)):
            for v in value:
                visit(v)
        else:
            visit(value)
    return {name: {"mu": float(found[frame].mu), "unilateral": bool(found[frame].unilateral)}
            for name, frame in names.items() if frame in found}


def static_scene(plant) -> list[dict]:
    """The plant's ground and static bodies, read back from PyBullet's visual shapes (so
    every way a body was made counts, the ladder's segmented rungs included), or from the
    plant's own ``static_scene()`` where it has one (MuJoCo)."""
    if hasattr(plant, "static_scene"):
        return plant.static_scene()
    out = []
    c = plant.client
    if getattr(plant, "ground", None) is not None:
        out.append({"kind": "ground", "position": [0.0, 0.0, 0.0], "quaternion": [0.0, 0.0, 0.0, 1.0]})
    for body in getattr(plant, "static_bodies", []):
        base_p, base_q = c.getBasePositionAndOrientation(body)
        for shape in c.getVisualShapeData(body):
            kind = _PB_GEOM.get(shape[2])
            if kind is None:
                continue
            p, q = c.multiplyTransforms(base_p, base_q, shape[5], shape[6])
            d = {"kind": kind, "body": int(body), "position": list(p), "quaternion": list(q), "rgba": list(shape[7])}
            dims = shape[3]
            if kind == "box":
                d["size"] = list(dims)
            elif kind in ("cylinder", "capsule"):
                d["length"], d["radius"] = float(dims[0]), float(dims[1])
            else:
                d["radius"] = float(dims[0])
            out.append(d)
    return out


def added_frames(model) -> list[dict]:
    """Operational frames (``OP_FRAME``: never made by the URDF parser) with their placement
    in their parent joint's frame."""
    import pinocchio as pin

    out = []
    for f in model.frames:
        if f.type != pin.FrameType.OP_FRAME:
            continue
        xq = pin.SE3ToXYZQUAT(f.placement)
        out.append({"name": f.name, "parent_joint": model.names[f.parentJoint], "translation": xq[:3].tolist(),
                    "quaternion": xq[3:].tolist()})
    return out


def planned_swing_paths(pattern, t_offset: float = 0.0) -> list[dict]:
    """Each swing of the walking pattern, sampled: the foot's planned positions while the
    pattern's phase names it the swing foot."""
    duration = float(getattr(pattern, "duration", 0.0))
    ts = np.arange(0.0, duration + 1e-9, SWING_SAMPLE_S)
    paths = []
    current = {}
    for t in ts:
        swing = pattern.phase(float(t)).swing_side
        for side in ("left", "right"):
            if side == swing:
                current.setdefault(side, []).append((float(t), pattern.foot_pose(side, float(t)).pos.tolist()))
            elif side in current:
                pts = current.pop(side)
                pts.append((float(t), pattern.foot_pose(side, float(t)).pos.tolist()))  # the landing pose
                paths.append(_path(side, pts, t_offset))
    for side, pts in current.items():
        paths.append(_path(side, pts, t_offset))
    return paths


def _path(side, pts, t_offset):
    return {"side": side, "t": [t + t_offset for t, _ in pts], "pos": [p for _, p in pts]}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x
