"""Robot descriptions: what the behaviours need to know of a humanoid, as data (one TOML file).

A description names the URDF (and optional SRDF), the sole and hand frames, the sole size,
the pelvis / torso / head frames, which joints are arms, the reference posture and each
behaviour's per-robot parameters. :func:`load_description` reads and checks one;
``wbc.load_robot`` builds the :class:`~wbc.robot.Robot` from it. The format is documented in
docs/extending.md, "Add a robot"; ``talos.toml`` and ``g1.toml`` next to this file are examples.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path

from ..exceptions import WbcError

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

#: Folder of the descriptions shipped with the package (``wbc.load_robot("talos")``).
BUILTIN_DIR = Path(__file__).resolve().parent

#: Joint-name fragments that make a joint an arm joint when a description lists none.
DEFAULT_ARM_KEYWORDS = ("arm", "shoulder", "elbow", "wrist", "gripper", "hand")

#: Every key a description may have, per table (None: the top level); a key outside these is
#: refused, naming the nearest known one (a typo would otherwise be ignored silently).
_KEYS = {
    None: {"name", "urdf", "srdf", "package_dirs", "passive_joints", "feet", "hands", "frames", "joints",
           "added_frames", "posture", "collisions", "inertia", "walk", "jump", "window", "ladder", "stand"},
    "feet": {"left", "right", "sole", "clearance", "conditions"},
    "hands": {"left", "right"},
    "frames": {"pelvis", "torso", "head"},
    "joints": {"arms", "arm_keywords"},
    "posture": {"srdf", "joints", "feet_y", "name"},
    "added_frames": {"name", "parent", "translation", "rpy"},
}
_REQUIRED = {None: ("name", "urdf", "feet", "frames", "posture"), "feet": ("left", "right", "sole"),
             "frames": ("pelvis", "torso"), "added_frames": ("name", "parent")}


class DescriptionError(WbcError, ValueError):
    """A robot description that cannot be read or misses something (the message names it)."""


@dataclass
class AddedFrame:
    """An operational frame the URDF lacks, fixed to ``parent`` (a frame or joint) at
    ``translation`` [m] and roll-pitch-yaw ``rpy`` [rad] in the parent's frame."""

    name: str
    parent: str
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] | None = None


@dataclass
class RobotDescription:
    """One robot as data (see docs/extending.md, "Add a robot"). Paths are absolute."""

    name: str
    urdf: Path
    srdf: Path | None
    source: Path | None  # the TOML file, when read from one
    feet: dict[str, str]
    sole_size: tuple[float, float]  # (lx, ly) [m], centred on each sole frame
    sole_clearance: float  # sole frame above the bottom of the collision geometry [m]
    hands: dict[str, str]
    pelvis: str
    torso: str
    head: str | None
    arm_joints: tuple[str, ...] | None  # explicit list, or None: by arm_keywords
    arm_keywords: tuple[str, ...]
    posture_srdf: str | None  # the SRDF's name of the reference posture
    posture_joints: dict[str, float]  # joint values over the neutral posture [rad]
    posture_feet_y: float | None  # soles moved to y = ±feet_y (flat, parallel) by IK
    package_dirs: tuple[str, ...] = ()
    sole_conditions: str = "separate"  # the soles' PlaneContact conditions ("separate" or "corners")
    passive_joints: tuple[str, ...] = ()
    added_frames: list[AddedFrame] = field(default_factory=list)
    collisions: list[dict] = field(default_factory=list)  # extra collision shapes for the plant
    inertia: dict[str, dict[str, float]] = field(default_factory=dict)  # URDF link -> corrected tensor entries
    behaviours: dict[str, dict] = field(default_factory=dict)  # per-behaviour parameters
    text: str | None = None  # the TOML text it was read from (a run's log keeps it for its replay)

    def params(self, behaviour: str) -> dict:
        """The description's table of ``behaviour`` (e.g. ``"walk"``), {} when absent."""
        return dict(self.behaviours.get(behaviour, {}))


def builtin_names() -> list[str]:
    """Names of the descriptions shipped with the package."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def description_path(name_or_path) -> Path:
    """The TOML file of a built-in name (``"talos"``) or of a path (``"my/robot.toml"``)."""
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text or "\\" in text:
        path = Path(text).expanduser()
        if not path.is_file():
            raise DescriptionError(f"robot description not found: {path}")
        return path.resolve()
    path = BUILTIN_DIR / f"{text.lower()}.toml"
    if not path.is_file():
        raise DescriptionError(f"unknown robot {text!r}; available: {builtin_names()} or a description file (*.toml)")
    return path


def _check_keys(table: dict, section, where: str) -> None:
    known = _KEYS.get(section)
    if known is not None:
        for key in table:
            if key not in known:
                near = difflib.get_close_matches(key, sorted(known), n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else f"; known: {sorted(known)}"
                raise DescriptionError(f"{where}: unknown key {_qual(section, key)!r}{hint}")
    for key in _REQUIRED.get(section, ()):
        if key not in table:
            raise DescriptionError(f"{where}: missing key {_qual(section, key)!r}")


def _qual(section, key) -> str:
    return key if section is None else f"{section}.{key}"


def _floats(value, n: int, what: str, where: str) -> tuple[float, ...]:
    try:
        out = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        out = ()
    if len(out) != n:
        raise DescriptionError(f"{where}: {what} must be a list of {n} numbers, got {value!r}")
    return out


def example_robot_data_dir() -> Path:
    from ..robot import example_robot_data_dir as erd

    return erd()


def _resolve_file(value: str, base: Path | None, key: str, where: str) -> Path:
    """A file named in a description: absolute, relative to the description's folder, or
    relative to example-robot-data's ``robots`` folder (tried in that order)."""
    p = Path(value).expanduser()
    tried = [p] if p.is_absolute() else ([base / p] if base is not None else []) + [example_robot_data_dir() / p]
    for c in tried:
        if c.is_file():
            return c.resolve()
    raise DescriptionError(f"{where}: {key} file not found: {value!r} (tried {', '.join(str(c) for c in tried)})")


def read_description(data: dict, source: Path | None = None) -> RobotDescription:
    """Check a parsed description (a dict, as from TOML) and resolve its files."""
    where = str(source) if source is not None else "robot description"
    _check_keys(data, None, where)
    for section in ("feet", "hands", "frames", "joints", "posture"):
        if section in data and not isinstance(data[section], dict):
            raise DescriptionError(f"{where}: {section!r} must be a table")
        if section in data:
            _check_keys(data[section], section, where)
    base = source.parent if source is not None else None
    feet, frames, posture = data["feet"], data["frames"], data["posture"]
    added = []
    for i, f in enumerate(data.get("added_frames", [])):
        _check_keys(f, "added_frames", f"{where}: added_frames[{i}]")
        added.append(AddedFrame(str(f["name"]), str(f["parent"]),
                                _floats(f.get("translation", (0, 0, 0)), 3, "translation", where),
                                _floats(f["rpy"], 3, "rpy", where) if "rpy" in f else None))
    if "srdf" not in posture and "joints" not in posture:
        raise DescriptionError(f"{where}: posture needs 'srdf' (a posture name in the SRDF) or 'joints' (values)")
    if "srdf" in posture and "srdf" not in data:
        raise DescriptionError(f"{where}: posture.srdf names an SRDF posture but the description has no 'srdf' file")
    joints = data.get("joints", {})
    sole = _floats(feet["sole"], 2, "feet.sole", where)
    if not all(x > 0 for x in sole):
        raise DescriptionError(f"{where}: feet.sole must be two positive lengths [m], got {feet['sole']!r}")
    conditions = str(feet.get("conditions", "separate"))
    if conditions not in ("separate", "corners"):
        raise DescriptionError(f"{where}: feet.conditions must be 'separate' or 'corners', got {conditions!r}")
    return RobotDescription(
        name=str(data["name"]),
        urdf=_resolve_file(str(data["urdf"]), base, "urdf", where),
        srdf=_resolve_file(str(data["srdf"]), base, "srdf", where) if "srdf" in data else None,
        source=source,
        feet={"left": str(feet["left"]), "right": str(feet["right"])},
        sole_size=sole,
        sole_clearance=float(feet.get("clearance", 0.0)),
        sole_conditions=conditions,
        hands={k: str(v) for k, v in data.get("hands", {}).items()},
        pelvis=str(frames["pelvis"]), torso=str(frames["torso"]),
        head=str(frames["head"]) if "head" in frames else None,
        arm_joints=tuple(str(j) for j in joints["arms"]) if "arms" in joints else None,
        arm_keywords=tuple(str(k) for k in joints.get("arm_keywords", DEFAULT_ARM_KEYWORDS)),
        posture_srdf=str(posture["srdf"]) if "srdf" in posture else None,
        posture_joints={str(k): float(v) for k, v in posture.get("joints", {}).items()},
        posture_feet_y=float(posture["feet_y"]) if "feet_y" in posture else None,
        package_dirs=tuple(str(_resolve_dir(d, base)) for d in data.get("package_dirs", [])),
        passive_joints=tuple(str(j) for j in data.get("passive_joints", [])),
        added_frames=added,
        collisions=[dict(c) for c in data.get("collisions", [])],
        inertia=_inertia_fixes(data.get("inertia", {}), where),
        behaviours={k: dict(data[k]) for k in ("stand", "walk", "jump", "window", "ladder") if k in data},
    )


_TENSOR_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _inertia_fixes(table, where: str) -> dict:
    """``[inertia]``: URDF link -> the entries of its ``<inertia>`` (kg m², about the link's CoM
    in its inertial frame) that replace the URDF's, for a tensor no rigid body has."""
    if not isinstance(table, dict):
        raise DescriptionError(f"{where}: 'inertia' must be a table of links")
    out = {}
    for link, entries in table.items():
        if not isinstance(entries, dict) or not entries:
            raise DescriptionError(f"{where}: inertia.{link} must be a table of {list(_TENSOR_KEYS)}")
        for key, value in entries.items():
            if key not in _TENSOR_KEYS:
                raise DescriptionError(f"{where}: unknown key 'inertia.{link}.{key}'; known: {list(_TENSOR_KEYS)}")
            if not isinstance(value, (int, float)):
                raise DescriptionError(f"{where}: inertia.{link}.{key} must be a number, got {value!r}")
        out[str(link)] = {k: float(v) for k, v in entries.items()}
    return out


def _resolve_dir(value: str, base: Path | None) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() or base is None else (base / p).resolve()


def load_description(name_or_path) -> RobotDescription:
    """Read and check a description: a built-in name or a TOML file's path."""
    path = description_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DescriptionError(f"{path}: not UTF-8 text, as TOML must be: {exc}") from None
    return description_from_text(text, path)


def description_from_text(text: str, source) -> RobotDescription:
    """Read and check a description's TOML ``text``; ``source`` is the file it was (or will be
    said to be) read from: errors name it and relative paths are resolved beside it first
    (the file itself need not exist: a replay rebuilds a run's robot from the text its log kept)."""
    source = Path(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DescriptionError(f"{source}: not valid TOML: {exc}") from None
    desc = read_description(data, source)
    desc.text = text
    return desc


__all__ = ["AddedFrame", "DescriptionError", "RobotDescription", "builtin_names", "description_from_text",
           "description_path", "load_description", "read_description"]
