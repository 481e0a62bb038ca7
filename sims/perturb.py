"""Plant perturbations: the simulated robot differs from the controller's model, its sensors
are noisy, its actuators noisy, biased and late, and it is pushed at random.

Where each acts in the control loop (one plant step ``dt``, a control step every
``control_period`` plant steps)::

    q, v  = plant.state()            true state of the (possibly re-weighted) simulated robot
    q̃, ṽ  = q ⊕ n_q, v + n_v          state noise: what the behaviour and the controller read
    τ_k   = controller(q̃, ṽ)          held until the next control step
    τ_a   = τ_{k-L} + b + n_τ         latency L plant steps, bias b, white noise n_τ per step
    plant.step(τ_a)                  with the pushes (given and random) active at that time

* ``mass_scale`` S: every link's mass and rotational inertia × S in the plant
  (:meth:`PyBulletPlant.scale_masses`); the controller keeps the nominal model.
* ``com_offset`` (m, in the frame of ``com_link``, default the torso): that link's centre of
  mass moved in the plant (:meth:`PyBulletPlant.shift_com`).
* ``friction`` μ: the ground's Coulomb coefficient in the plant; the controller keeps its own
  assumed μ (the behaviours' ``--mu``), the metrics' friction use is against the plant's.
* ``torque_noise`` σ_τ (N·m): n_τ ~ N(0, σ_τ²), independent per joint and per plant step.
* ``torque_bias`` σ_b (N·m): b ~ N(0, σ_b²) per joint, drawn once per run (a calibration
  offset), the drawn values recorded.
* ``latency_ms``: the torque applied to the plant is the one computed ``L = round(latency /
  dt)`` plant steps earlier (until then, the first computed torque).
* ``state_noise`` (σ_q, σ_v[, σ_θ, σ_ω]): white, per control step, on what the controller
  reads: joint positions (rad) and velocities (rad/s), the base orientation (a rotation of
  N(0, σ_θ²) per axis, rad, applied on the right: base frame) and the base angular velocity
  (rad/s); σ_θ, σ_ω default to σ_q, σ_v. The base position and linear velocity come from a
  state estimator whose error is not modelled (they are read exact).
* ``random_pushes``: N pushes on the torso, each of impulse uniform in [0, I_max] N·s over a
  duration (default 0.1 s), in a horizontal direction uniform in [0°, 360°) (0° = +x, 90° =
  +y, world frame) and starting at a time uniform in [t0, t1].

Every random choice of a run comes from one ``numpy.random.Generator`` seeded by the run's
seed, drawn in a fixed order (the random pushes, the torque bias, then the noise of each
step), so a run is a function of its seed and its parameters.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field

import numpy as np
import pinocchio as pin

from wbc.exceptions import WbcError

#: the link a push or a CoM offset goes to when none is named (the behaviours' torso)
TORSO_LINK = {"talos": "torso_2_link", "g1": "torso_link"}

#: ``--state-noise real``: σ_q, σ_v, σ_θ, σ_ω of a 19-bit absolute joint encoder (2π/2¹⁹ =
#: 1.2e-5 rad a count: σ_q = 1e-5 rad with its electrical noise; the velocity by a finite
#: difference at 1 kHz: σ_v = √2 σ_q / 1 ms ≈ 0.015 rad/s) and a MEMS AHRS of the class of the
#: MicroStrain 3DM-GX5-25 (roll/pitch accuracy about ±0.25°, so σ_θ = 0.004 rad; gyro noise
#: density about 0.005 °/s/√Hz over a 500 Hz band, so σ_ω = 0.002 rad/s): typical figures of
#: the class, not one robot's measured sensors.
REAL_SENSORS = (1e-5, 0.015, 0.004, 0.002)


def _floats(text: str, what: str, n=None) -> list[float]:
    try:
        vals = [float(x) for x in str(text).split(",")]
    except ValueError:
        raise WbcError(f"bad {what} {text!r}: expected comma-separated numbers") from None
    if n is not None and len(vals) not in (n if isinstance(n, tuple) else (n,)):
        raise WbcError(f"bad {what} {text!r}: expected {' or '.join(map(str, n if isinstance(n, tuple) else (n,)))} numbers")
    if not all(math.isfinite(v) for v in vals):
        raise WbcError(f"bad {what} {text!r}: not finite")
    return vals


@dataclass
class RandomPushes:
    """``N:IMPULSE_MAX[:DURATION[:T0,T1[:LINK]]]``: N pushes of impulse uniform in [0,
    IMPULSE_MAX] N·s, DURATION s each (0.1), horizontal direction uniform, start uniform in
    [T0, T1] s (default: from 0.5 s to 1 s before the run's end), on LINK (the torso)."""

    count: int
    impulse_max: float
    duration: float = 0.1
    t_range: tuple | None = None
    link: str | None = None

    @classmethod
    def parse(cls, text: str) -> "RandomPushes":
        parts = str(text).split(":")
        usage = "expected N:IMPULSE_MAX[:DURATION[:T0,T1[:LINK]]], e.g. 1:25:0.1:1,4"
        if not 2 <= len(parts) <= 5:
            raise WbcError(f"bad random pushes {text!r}: {usage}")
        try:
            count, imax = int(parts[0]), float(parts[1])
            dur = float(parts[2]) if len(parts) > 2 and parts[2] else 0.1
            t_range = tuple(float(x) for x in parts[3].split(",")) if len(parts) > 3 and parts[3] else None
        except ValueError:
            raise WbcError(f"bad random pushes {text!r}: {usage}") from None
        out = cls(count, imax, dur, t_range, parts[4] if len(parts) > 4 and parts[4] else None)
        out.validate()
        return out

    def validate(self) -> None:
        if self.count < 0 or not (math.isfinite(self.impulse_max) and self.impulse_max >= 0):
            raise WbcError(f"random pushes: count must be >= 0 and IMPULSE_MAX a number >= 0, "
                           f"got {self.count}, {self.impulse_max}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise WbcError(f"random pushes: duration must be > 0 s, got {self.duration}")
        if self.t_range is not None and (len(self.t_range) != 2 or not self.t_range[0] <= self.t_range[1]
                                         or not all(math.isfinite(x) for x in self.t_range)):
            raise WbcError(f"random pushes: the time range must be T0,T1 with T0 <= T1, got {self.t_range}")

    def draw(self, rng: np.random.Generator, run_duration: float, default_link: str) -> list:
        """The pushes of one run (:class:`sims.runner.PushSpec`), from ``rng``."""
        t0, t1 = self.t_range if self.t_range is not None else (0.5, max(0.5, run_duration - 1.0))
        out = []
        for _ in range(self.count):
            impulse = rng.uniform(0.0, self.impulse_max)
            direction = rng.uniform(0.0, 360.0)
            start = rng.uniform(t0, t1)
            out.append(push_spec(self.link or default_link, impulse, direction, self.duration, start))
        return out


def push_spec(link: str, impulse: float, direction_deg: float, duration: float, start: float):
    """A horizontal push of ``impulse`` N·s over ``duration`` s toward ``direction_deg``
    (0° = +x, 90° = +y, world frame) as a :class:`sims.runner.PushSpec`."""
    from .runner import PushSpec

    a = math.radians(direction_deg)
    f = impulse / duration
    return PushSpec(link, np.array([f * math.cos(a), f * math.sin(a), 0.0]), float(duration), float(start))


@dataclass
class Perturbations:
    """How the plant differs from the controller's model (see the module docstring); the
    defaults are the nominal plant."""

    mass_scale: float = 1.0
    com_offset: tuple = (0.0, 0.0, 0.0)
    com_link: str | None = None
    friction: float | None = None
    torque_noise: float = 0.0
    torque_bias: float = 0.0
    latency_ms: float = 0.0
    state_noise: tuple = (0.0, 0.0)
    random_pushes: RandomPushes | None = None
    #: filled by :func:`apply`: what was drawn (bias values, pushes) and the latency in steps
    drawn: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_args(cls, args) -> "Perturbations":
        """From the command line's ``--mass-scale`` ... ``--random-pushes``."""
        sn = getattr(args, "state_noise", None)
        state_noise = (0.0, 0.0) if sn is None else (REAL_SENSORS if str(sn).strip() == "real"
                                                     else tuple(_floats(sn, "--state-noise", (2, 4))))
        com = getattr(args, "com_offset", None)
        rp = getattr(args, "random_pushes", None)
        out = cls(mass_scale=float(getattr(args, "mass_scale", 1.0)),
                  com_offset=(0.0, 0.0, 0.0) if com is None else tuple(_floats(com, "--com-offset", 3)),
                  com_link=getattr(args, "com_link", None),
                  friction=getattr(args, "friction", None),
                  torque_noise=float(getattr(args, "torque_noise", 0.0)),
                  torque_bias=float(getattr(args, "torque_bias", 0.0)),
                  latency_ms=float(getattr(args, "latency", 0.0)),
                  state_noise=state_noise,
                  random_pushes=None if rp is None else RandomPushes.parse(rp))
        out.validate()
        return out

    def validate(self) -> None:
        def nonneg(name, x):
            if not (math.isfinite(x) and x >= 0):
                raise WbcError(f"{name} must be a finite number >= 0, got {x}")

        if not (math.isfinite(self.mass_scale) and self.mass_scale > 0):
            raise WbcError(f"--mass-scale must be > 0, got {self.mass_scale}")
        if len(self.com_offset) != 3 or not all(math.isfinite(x) for x in self.com_offset):
            raise WbcError(f"--com-offset must be three finite numbers X,Y,Z (m), got {self.com_offset}")
        if self.friction is not None and not (math.isfinite(self.friction) and self.friction > 0):
            raise WbcError(f"--friction must be > 0, got {self.friction}")
        nonneg("--torque-noise", self.torque_noise)
        nonneg("--torque-bias", self.torque_bias)
        nonneg("--latency", self.latency_ms)
        if len(self.state_noise) not in (2, 4):
            raise WbcError(f"--state-noise must be SIGMA_Q,SIGMA_V[,SIGMA_ORIENTATION,SIGMA_GYRO], got {self.state_noise}")
        for x in self.state_noise:
            nonneg("--state-noise", x)
        if self.random_pushes is not None:
            self.random_pushes.validate()

    @property
    def acts_on_signals(self) -> bool:
        """Noise, bias or latency: the plant is wrapped (:class:`PerturbedPlant`)."""
        return self.torque_noise > 0 or self.torque_bias > 0 or self.latency_ms > 0 or any(x > 0 for x in self.state_noise)

    def record(self) -> dict:
        """What ``metrics.json`` keeps under ``perturbations``."""
        d = asdict(self)
        d.pop("drawn")
        d["com_offset_m"] = list(d.pop("com_offset"))
        sq, sv, *rest = self.state_noise
        st, sw = rest if rest else (sq, sv)
        d["state_noise"] = {"joint_position_rad": sq, "joint_velocity_rad_s": sv, "base_orientation_rad": st,
                            "base_angular_velocity_rad_s": sw}
        d["torque_noise_nm"], d["torque_bias_sigma_nm"] = d.pop("torque_noise"), d.pop("torque_bias")
        d.update(self.drawn)
        return d


def apply(plant, pert: Perturbations, behaviour, rng: np.random.Generator, run_duration: float):
    """Perturb ``plant`` (built for ``behaviour``) as ``pert`` says: returns ``(plant, pushes)``,
    the plant to step (wrapped in a :class:`PerturbedPlant` when noise, bias or latency act)
    and the random pushes drawn from ``rng`` (:class:`sims.runner.PushSpec` list)."""
    pert.validate()
    pert.drawn = {}
    robot = behaviour.robot
    torso = TORSO_LINK.get(robot.name, getattr(robot, "torso_frame", None))
    if pert.mass_scale != 1.0:
        plant.scale_masses(pert.mass_scale)
    if any(x != 0.0 for x in pert.com_offset):
        link = pert.com_link or torso
        if link is None:
            raise WbcError(f"--com-offset: robot {robot.name!r} has no default torso link; name one (com_link)")
        plant.shift_com(link, np.asarray(pert.com_offset, float))
        pert.drawn["com_link"] = link
    if pert.friction is not None:
        plant.set_friction(plant.ground, pert.friction)
        behaviour.ground_friction = float(pert.friction)  # the metrics' friction use, against the plant's μ
    pushes = []
    if pert.random_pushes is not None:
        link = pert.random_pushes.link or torso
        pushes = pert.random_pushes.draw(rng, run_duration, link)
        pert.drawn["random_pushes_drawn"] = [
            {"link": p.link, "force_n": p.force.tolist(), "impulse_ns": float(np.linalg.norm(p.force) * p.duration),
             "direction_deg": float(math.degrees(math.atan2(p.force[1], p.force[0])) % 360.0),
             "start_s": p.start, "duration_s": p.duration} for p in pushes]
    steps = int(round(pert.latency_ms * 1e-3 / plant.dt))
    pert.drawn["latency_steps"] = steps
    if not pert.acts_on_signals:
        return plant, pushes
    k = len(robot.actuated_joint_names)
    bias = rng.normal(0.0, pert.torque_bias, k) if pert.torque_bias > 0 else np.zeros(k)
    pert.drawn["torque_bias_drawn_nm"] = dict(zip(robot.actuated_joint_names, bias.tolist())) if pert.torque_bias > 0 else {}
    return PerturbedPlant(plant, rng, latency_steps=steps, torque_noise=pert.torque_noise, torque_bias=bias,
                          state_noise=pert.state_noise, floating_base=robot.floating_base), pushes


class PerturbedPlant:
    """Any plant (``state()``, ``step(tau)``, the rest forwarded) with noisy sensors and
    noisy, biased, late actuators; ``true_state()`` and ``applied_torque`` give what the
    wrapped plant really has. Draws from ``rng`` only for the perturbations that act."""

    def __init__(self, plant, rng: np.random.Generator, *, latency_steps: int = 0, torque_noise: float = 0.0,
                 torque_bias=None, state_noise=(0.0, 0.0), floating_base: bool = True):
        self.__dict__.update(_plant=plant, _rng=rng, latency_steps=int(latency_steps), torque_noise=float(torque_noise),
                             torque_bias=None if torque_bias is None or not np.any(torque_bias)
                                         else np.asarray(torque_bias, float),
                             _pending=deque(), applied_torque=None, _floating=bool(floating_base))
        sq, sv, *rest = (float(x) for x in state_noise)
        st, sw = rest if rest else (sq, sv)
        self.__dict__.update(_sigma=(sq, sv, st, sw), _noisy_state=any(x > 0 for x in (sq, sv, st, sw)))

    def __getattr__(self, name):
        return getattr(self._plant, name)

    def __setattr__(self, name, value):
        setattr(self._plant, name, value)

    @property
    def inner(self):
        return self._plant

    def true_state(self):
        return self._plant.state()

    def state(self):
        q, v = self._plant.state()
        if not self._noisy_state:
            return q, v
        sq, sv, st, sw = self._sigma
        rng = self._rng
        q, v = q.copy(), v.copy()
        j0q, j0v = (7, 6) if self._floating else (0, 0)
        if sq > 0:
            q[j0q:] += rng.normal(0.0, sq, q.size - j0q)
        if sv > 0:
            v[j0v:] += rng.normal(0.0, sv, v.size - j0v)
        if self._floating:
            if st > 0:
                R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix() @ pin.exp3(rng.normal(0.0, st, 3))
                xyzw = pin.Quaternion(R).coeffs()
                q[3:7] = xyzw
            if sw > 0:
                v[3:6] += rng.normal(0.0, sw, 3)
        return q, v

    def step(self, tau_k) -> None:
        tau = np.asarray(tau_k, dtype=float)
        if self.latency_steps:
            pending = self._pending
            pending.append(tau.copy())
            tau = pending[0] if len(pending) <= self.latency_steps else pending.popleft()
            # until L commands have been queued the first one is applied (held from before t = 0)
        if self.torque_bias is not None:
            tau = tau + self.torque_bias
        if self.torque_noise > 0:
            tau = tau + self._rng.normal(0.0, self.torque_noise, tau.size)
        self.__dict__["applied_torque"] = tau
        self._plant.step(tau)
