"""A run folder read for replay: ``log.npz`` (per-step arrays + ``meta``) and ``metrics.json``.

Every problem with the folder is a :class:`ViewerError` that says what is missing and the
command that writes a folder the viewer can read.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wbc.exceptions import WbcError

from ..log import LOG_FORMAT_VERSION

#: per-step arrays the replay cannot do without
REQUIRED_KEYS = ("t", "q", "com", "com_ref")


class ViewerError(WbcError):
    """A run folder the viewer cannot show, a port it cannot use, a missing dependency."""


@dataclass
class Run:
    path: Path
    log: dict
    meta: dict
    metrics: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.name or str(self.path)

    @property
    def t(self) -> np.ndarray:
        return self.log["t"]

    @property
    def q(self) -> np.ndarray:
        return self.log["q"]

    @property
    def robot(self) -> str:
        return self.meta["robot"]

    @property
    def fell_at(self):
        return self.meta.get("fell_at_s")

    def contacts(self) -> list[str]:
        """Contact names with a logged position and wrenches (tracked and behaviour-logged)."""
        names = []
        for key in self.log:
            if key.endswith("/pos"):
                name = key[: -len("/pos")]
                if f"{name}/f_pred" in self.log or f"{name}/f_meas" in self.log:
                    names.append(name)
        return names

    def index_at(self, t: float) -> int:
        """The logged step shown at time ``t``: the last one at or before it."""
        i = int(np.searchsorted(self.t, t + 1e-9, side="right")) - 1
        return min(max(i, 0), len(self.t) - 1)


def _regenerate_hint(folder: Path, metrics: dict, meta: dict | None = None) -> str:
    """The command that writes the folder again; ``meta`` (the log's, when it could be read)
    gives the description file of a robot that was given as one."""
    meta = meta if isinstance(meta, dict) else {}
    beh = meta.get("behaviour") or metrics.get("behaviour", "<behaviour>")
    robot = _robot_argument(meta, metrics)
    extra = f" --robot {robot}" if robot else ""
    return f"regenerate it with: python -m sims {beh}{extra} --out {folder} (and the run's other options)"


def _robot_argument(meta: dict, metrics: dict) -> str | None:
    """``--robot`` of the run: the description file's path the run read (a robot given as a
    file), else the robot's name (a built-in description is named by it)."""
    from wbc.robots import BUILTIN_DIR

    name = meta.get("robot") or metrics.get("robot")
    record = meta.get("robot_description")
    source = record.get("source") if isinstance(record, dict) else None
    if source and not (Path(source).parent == BUILTIN_DIR and Path(source).stem == name):
        return str(source)
    return name


def _readable_meta(log: dict) -> dict:
    """The log's meta record if it is readable JSON (for the hint of a log the viewer refuses)."""
    try:
        meta = json.loads(str(log["meta"]))
    except (KeyError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def load_run(folder) -> Run:
    """Read ``folder`` (a ``python -m sims <behaviour> --out`` folder) or raise ViewerError."""
    folder = Path(folder)
    if not folder.exists():
        raise ViewerError(f"{folder}: no such folder")
    if folder.is_file() and folder.name == "log.npz":
        folder = folder.parent
    if not folder.is_dir():
        raise ViewerError(f"{folder}: not a folder (give the run's --out folder)")
    metrics = {}
    mpath = folder / "metrics.json"
    if mpath.is_file():
        try:
            metrics = json.loads(mpath.read_text())
        except json.JSONDecodeError as exc:
            raise ViewerError(f"{mpath}: not valid JSON ({exc})") from None
    lpath = folder / "log.npz"
    if not lpath.is_file():
        raise ViewerError(f"{folder}: no log.npz (a run folder has log.npz and metrics.json); "
                          f"{_regenerate_hint(folder, metrics)}")
    try:
        with np.load(lpath, allow_pickle=False) as z:
            log = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ViewerError(f"{lpath}: cannot read it ({exc})") from None
    version = int(log.pop("format_version")) if "format_version" in log else None
    missing = ["format_version"] if version is None else []
    missing += [k for k in ("meta", *REQUIRED_KEYS) if k not in log]
    if version is not None and version < LOG_FORMAT_VERSION and not missing:
        missing.append(f"format {LOG_FORMAT_VERSION} (this log is format {version})")
    if missing:
        raise ViewerError(f"{lpath}: a log of an older format, without {', '.join(missing)} (the scene, robot, "
                          f"pushes and footsteps the replay needs are saved from log format {LOG_FORMAT_VERSION} on); "
                          f"{_regenerate_hint(folder, metrics, _readable_meta(log))}")
    if version > LOG_FORMAT_VERSION:
        raise ViewerError(f"{lpath}: log format {version} is newer than this viewer's {LOG_FORMAT_VERSION}: update the toolbox")
    try:
        meta = json.loads(str(log.pop("meta")))
    except json.JSONDecodeError as exc:
        raise ViewerError(f"{lpath}: its meta record is not valid JSON ({exc}); {_regenerate_hint(folder, metrics)}") from None
    for key in ("robot", "scene"):
        if key not in meta:
            raise ViewerError(f"{lpath}: its meta record has no {key!r}; {_regenerate_hint(folder, metrics, meta)}")
    n = len(log["t"])
    if n == 0:
        raise ViewerError(f"{lpath}: the log has no step (the run stopped before its first control step)")
    bad = [k for k in REQUIRED_KEYS if len(log[k]) != n]
    if bad:
        raise ViewerError(f"{lpath}: {', '.join(bad)} do not have one row per logged step ({n}): the file is damaged")
    if not np.all(np.isfinite(log["q"])):
        raise ViewerError(f"{lpath}: q has NaN or inf entries: the replay cannot place the robot")
    return Run(folder, log, meta, metrics)
