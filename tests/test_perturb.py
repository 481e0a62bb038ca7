"""Plant perturbations (sims.perturb): each flag makes the plant differ from the nominal one
in exactly its own way — masses and CoMs read back from PyBullet and checked by momentum
balance, the applied torque delayed by exactly L steps, noise statistics against their
distributions — and a run is a function of its seed."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

import wbc
from sims.cli import main
from sims.perturb import REAL_SENSORS, Perturbations, PerturbedPlant, RandomPushes, apply
from sims.plant import PyBulletPlant
from sims.runner import RunConfig, Runner
from wbc.exceptions import WbcError


@pytest.fixture(scope="module")
def talos():
    return wbc.load_robot("talos")


def _in_the_air(plant, robot, height=3.0):
    q = robot.q_reference("half_sitting").copy()
    q[2] = height
    plant.reset(q)
    return q


def _plant_com(plant) -> np.ndarray:
    """The simulated whole-body CoM: PyBullet's link CoM positions weighted by its masses."""
    c, body = plant.client, plant.body
    m0 = c.getDynamicsInfo(body, -1)[0]
    total, acc = m0, m0 * np.array(c.getBasePositionAndOrientation(body)[0])
    for li in range(plant.num_links):
        m = c.getDynamicsInfo(body, li)[0]
        if m > 0:
            total += m
            acc += m * np.array(c.getLinkState(body, li, computeForwardKinematics=True)[0])
    return acc / total


# ----------------------------------------------------------------- mass and CoM
def test_scale_masses_reads_back_and_obeys_momentum_balance(talos):
    s = 1.13
    with PyBulletPlant(talos) as nominal, PyBulletPlant(talos) as plant:
        plant.scale_masses(s)
        a, b = nominal.link_inertias(), plant.link_inertias()
        for name, (m, inertia, com) in a.items():
            m2, inertia2, com2 = b[name]
            assert m2 == pytest.approx(s * m, rel=1e-12, abs=0), name
            np.testing.assert_allclose(inertia2, s * inertia, rtol=1e-12, err_msg=name)
            np.testing.assert_array_equal(com2, com, err_msg=name)  # the CoMs did not move
        assert plant.mass == pytest.approx(s * pin.computeTotalMass(talos.model), rel=1e-12)
        # a horizontal push in the air: Δ(CoM velocity) = F T / (s M); a uniform scale leaves the
        # CoM where the nominal model has it, so Pinocchio's CoM velocity is the plant's
        F, n = 120.0, 20
        dv = {}
        for key, pl in (("nominal", nominal), ("scaled", plant)):
            _in_the_air(pl, talos)
            pl.add_push("base_link", [F, 0.0, 0.0], n * pl.dt)
            for _ in range(n):
                pl.step(np.zeros(len(talos.actuated_joint_names)))
            q1, v1 = pl.state()
            pin.centerOfMass(talos.model, talos.data, q1, v1)
            dv[key] = talos.data.vcom[0][0]
        # PyBullet conserves momentum to ~3e-4 here (the nominal plant's own error, the joints free)
        assert dv["scaled"] == pytest.approx(F * n * plant.dt / (s * pin.computeTotalMass(talos.model)), rel=1e-3)
        assert dv["nominal"] / dv["scaled"] == pytest.approx(s, rel=1e-4)


def test_shift_com_moves_only_that_link_and_keeps_the_state(talos):
    d = np.array([0.04, -0.02, 0.03])
    with PyBulletPlant(talos) as nominal, PyBulletPlant(talos) as plant:
        plant.scale_masses(1.05)
        q = _in_the_air(plant, talos)
        v = np.zeros(talos.nv)
        v[:6] = [0.1, 0.0, 0.0, 0.0, 0.2, 0.0]
        plant.reset(q, v)
        plant.shift_com("torso_2_link", d)
        q1, v1 = plant.state()
        np.testing.assert_allclose(q1, q, atol=1e-9)
        np.testing.assert_allclose(v1, v, atol=1e-9)
        a, b = nominal.link_inertias(), plant.link_inertias()
        for name, (m, inertia, com) in a.items():
            m2, inertia2, com2 = b[name]
            assert m2 == pytest.approx(1.05 * m, rel=1e-12, abs=0), name  # the scale survives the reload
            np.testing.assert_allclose(com2 - com, d if name == "torso_2_link" else 0.0, atol=1e-12, err_msg=name)
        # the whole-body CoM moves by m_torso R_torso d / M (world) against the nominal plant's
        _in_the_air(nominal, talos)
        nominal.reset(q, v)
        m_torso, M = a["torso_2_link"][0], sum(x[0] for x in a.values())
        R = plant.link_origin("torso_2_link").rotation
        np.testing.assert_allclose(_plant_com(plant) - _plant_com(nominal), m_torso * R @ d / M, atol=1e-6)
        with pytest.raises(WbcError, match="offset_xyz"):
            plant.shift_com("torso_2_link", [0.0, 1.0])


def test_friction_and_mass_through_the_runner(talos):
    from sims.behaviours import Stand

    beh = Stand(talos)
    pert = Perturbations(mass_scale=0.9, friction=0.45, com_offset=(0.01, 0.0, 0.0))
    runner = Runner(beh, RunConfig(duration=0.05, quiet=True, perturbations=pert))
    plant = runner.plant
    assert isinstance(plant, PyBulletPlant)  # no noise, no latency: not wrapped
    assert plant.client.getDynamicsInfo(plant.ground, -1)[1] == pytest.approx(0.45)
    assert plant.mass_scale == pytest.approx(0.9)
    np.testing.assert_allclose(plant.com_shifts["torso_2_link"], [0.01, 0.0, 0.0])
    m = runner.run()
    rec = m["perturbations"]
    assert rec["mass_scale"] == 0.9 and rec["friction"] == 0.45 and rec["com_offset_m"] == [0.01, 0.0, 0.0]
    assert rec["com_link"] == "torso_2_link" and beh.ground_friction == 0.45


# ----------------------------------------------------------------- signals (any plant)
class StubPlant:
    """Records what it is given and returns a fixed state: the wrapper is plant-agnostic."""

    def __init__(self, nq=12, nv=11, k=5):
        self.dt = 1e-3
        self.q = np.arange(nq, dtype=float) * 0.1
        self.q[3:7] = [0.0, 0.0, np.sin(0.2), np.cos(0.2)]
        self.v = np.arange(nv, dtype=float) * 0.01
        self.applied = []
        self.k = k
        self.extra = "forwarded"

    def state(self):
        return self.q.copy(), self.v.copy()

    def step(self, tau):
        self.applied.append(np.array(tau, float))


@pytest.mark.parametrize("steps", [1, 3, 7])
def test_latency_delays_the_applied_torque_by_exactly_L_steps(steps):
    stub = StubPlant()
    p = PerturbedPlant(stub, np.random.default_rng(0), latency_steps=steps)
    cmds = [np.full(stub.k, float(i + 1)) for i in range(30)]
    for c in cmds:
        p.step(c)
    applied = np.array(stub.applied)
    np.testing.assert_array_equal(applied[steps:], np.array(cmds[:-steps]))
    np.testing.assert_array_equal(applied[:steps], np.array([cmds[0]] * steps))  # before: the first command
    assert p.extra == "forwarded" and p.inner is stub


def test_latency_ms_becomes_whole_plant_steps():
    rng = np.random.default_rng(0)

    class Beh:
        robot = type("R", (), {"name": "stub", "actuated_joint_names": list("abcde"), "floating_base": True})()

    for ms, steps in ((2.0, 2), (2.4, 2), (2.6, 3), (0.0, 0)):
        pert = Perturbations(latency_ms=ms)
        plant, _ = apply(StubPlant(), pert, Beh(), rng, 1.0)
        assert pert.drawn["latency_steps"] == steps
        assert getattr(plant, "latency_steps", 0) == steps


def test_torque_noise_and_bias_statistics():
    stub = StubPlant(k=6)
    sigma, n = 2.5, 4000
    bias = np.array([0.3, -0.2, 0.0, 1.0, 0.5, -1.5])
    p = PerturbedPlant(stub, np.random.default_rng(3), torque_noise=sigma, torque_bias=bias)
    cmd = np.linspace(-5, 5, 6)
    for _ in range(n):
        p.step(cmd)
    e = np.array(stub.applied) - cmd - bias
    # mean within 4 standard errors, std within 4 standard errors of a normal sample's std
    assert np.all(np.abs(e.mean(axis=0)) < 4 * sigma / np.sqrt(n))
    assert np.all(np.abs(e.std(axis=0) - sigma) < 4 * sigma / np.sqrt(2 * n))
    corr = np.corrcoef(e.T)[np.triu_indices(6, 1)]
    assert np.all(np.abs(corr) < 4 / np.sqrt(n))  # independent per joint
    lag1 = np.mean(e[1:] * e[:-1]) / sigma**2
    assert abs(lag1) < 4 / np.sqrt(n)  # white in time


def test_state_noise_statistics_and_what_stays_exact():
    stub = StubPlant(nq=7 + 8, nv=6 + 8)
    sq, sv, st, sw = 0.01, 0.2, 0.05, 0.03
    p = PerturbedPlant(stub, np.random.default_rng(5), state_noise=(sq, sv, st, sw))
    n = 3000
    Q, V, angles = [], [], []
    R0 = pin.Quaternion(stub.q[6], *stub.q[3:6]).toRotationMatrix()
    for _ in range(n):
        q, v = p.state()
        Q.append(q)
        V.append(v)
        assert np.linalg.norm(q[3:7]) == pytest.approx(1.0, abs=1e-12)
        angles.append(pin.log3(R0.T @ pin.Quaternion(q[6], *q[3:6]).toRotationMatrix()))
    Q, V, angles = np.array(Q), np.array(V), np.array(angles)
    np.testing.assert_array_equal(Q[:, :3], np.tile(stub.q[:3], (n, 1)))  # base position exact
    np.testing.assert_array_equal(V[:, :3], np.tile(stub.v[:3], (n, 1)))  # base linear velocity exact
    for x, s in ((Q[:, 7:] - stub.q[7:], sq), (V[:, 6:] - stub.v[6:], sv), (angles, st), (V[:, 3:6] - stub.v[3:6], sw)):
        assert np.all(np.abs(x.mean(axis=0)) < 4 * s / np.sqrt(n))
        assert np.all(np.abs(x.std(axis=0) - s) < 4 * s / np.sqrt(2 * n))
    np.testing.assert_array_equal(p.true_state()[0], stub.q)


@pytest.mark.parametrize("sigmas", [(0.01, 0.2, 0.05, 0.03), (0.0, 0.2, 0.05, 0.0), (0.01, 0.0, 0.0, 0.03)])
def test_state_noise_is_the_generators_normal_draws_in_their_documented_order(sigmas):
    """What a run reads is a function of its seed (sims.perturb): per control step, from the
    run's generator, N(0, σ_q²) for the joint positions, then N(0, σ_v²) for the joint
    velocities, N(0, σ_θ²) for the base rotation and N(0, σ_ω²) for the gyro, each drawn only
    when its σ > 0. The reference draws them one ``rng.normal`` call at a time; the plant's
    state must be those numbers to the bit."""
    stub = StubPlant(nq=7 + 8, nv=6 + 8)
    sq, sv, st, sw = sigmas
    p = PerturbedPlant(stub, np.random.default_rng(11), state_noise=sigmas)
    ref = np.random.default_rng(11)
    for _ in range(50):
        q, v = p.state()
        want_q, want_v = stub.q.copy(), stub.v.copy()
        if sq > 0:
            want_q[7:] += ref.normal(0.0, sq, 8)
        if sv > 0:
            want_v[6:] += ref.normal(0.0, sv, 8)
        if st > 0:
            R = pin.Quaternion(want_q[6], *want_q[3:6]).toRotationMatrix() @ pin.exp3(ref.normal(0.0, st, 3))
            want_q[3:7] = pin.Quaternion(R).coeffs()
        if sw > 0:
            want_v[3:6] += ref.normal(0.0, sw, 3)
        np.testing.assert_array_equal(q, want_q)
        np.testing.assert_array_equal(v, want_v)
        ref.normal(0.0, 1.0, 5)  # the plant's own later draws (torque noise) share the stream
        p._rng.normal(0.0, 1.0, 5)


def test_random_pushes_are_drawn_from_their_distribution():
    rp = RandomPushes.parse("400:30:0.2:1,3:base_link")
    pushes = rp.draw(np.random.default_rng(1), 5.0, "torso_2_link")
    imp = np.array([np.linalg.norm(p.force) * p.duration for p in pushes])
    ang = np.degrees(np.array([np.arctan2(p.force[1], p.force[0]) for p in pushes])) % 360
    start = np.array([p.start for p in pushes])
    assert all(p.link == "base_link" and p.force[2] == 0.0 and p.duration == 0.2 for p in pushes)
    for x, lo, hi in ((imp, 0, 30), (ang, 0, 360), (start, 1, 3)):
        assert x.min() >= lo and x.max() <= hi
        # uniform: the mean within 4 standard errors ((hi - lo) / √12 / √n)
        assert abs(x.mean() - 0.5 * (lo + hi)) < 4 * (hi - lo) / np.sqrt(12 * len(x))
    # default: up to 1 s before the end
    assert RandomPushes.parse("2:10").draw(np.random.default_rng(0), 3.0, "t")[0].start <= 2.0


@pytest.mark.parametrize("bad", ["x:10", "1", "1:-2", "1:2:0", "1:2:0.1:3,1", "1:2:3:4:5:6"])
def test_bad_random_pushes(bad):
    with pytest.raises(WbcError, match="random pushes"):
        RandomPushes.parse(bad)


# ----------------------------------------------------------------- seeds and the CLI
def _run(talos, seed, **kw):
    from sims.behaviours import Stand

    pert = Perturbations(torque_noise=1.0, state_noise=REAL_SENSORS, random_pushes=RandomPushes(1, 20.0, 0.05, (0.0, 0.05)), **kw)
    runner = Runner(Stand(talos), RunConfig(duration=0.1, quiet=True, seed=seed, perturbations=pert))
    m = runner.run()
    return runner.log, m


def test_one_seed_one_run_two_seeds_two_runs(talos):
    a, ma = _run(talos, 11)
    b, mb = _run(talos, 11)
    c, mc = _run(talos, 12)
    for key in ("q", "v", "tau"):
        np.testing.assert_array_equal(a[key], b[key])
    assert ma["perturbations"] == mb["perturbations"]
    assert not np.array_equal(a["tau"], c["tau"])
    assert ma["perturbations"]["random_pushes_drawn"] != mc["perturbations"]["random_pushes_drawn"]


def test_cli_records_perturbations(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["stand", "--duration", "0.05", "--quiet", "--no-baseline", "--out", str(out), "--seed", "4",
               "--mass-scale", "1.05", "--latency", "2", "--torque-noise", "0.5", "--torque-bias", "0.2",
               "--state-noise", "real", "--random-pushes", "1:10:0.1:0,0.02", "--friction", "0.8"])
    assert rc == 0
    rec = json.loads((out / "metrics.json").read_text())["perturbations"]
    assert rec["mass_scale"] == 1.05 and rec["latency_ms"] == 2.0 and rec["latency_steps"] == 2
    assert rec["torque_noise_nm"] == 0.5 and rec["friction"] == 0.8
    assert rec["state_noise"]["joint_position_rad"] == REAL_SENSORS[0]
    assert len(rec["torque_bias_drawn_nm"]) == len(wbc.load_robot("talos").actuated_joint_names)
    assert len(rec["random_pushes_drawn"]) == 1 and rec["random_pushes_drawn"][0]["impulse_ns"] <= 10.0


@pytest.mark.parametrize("flags, match", [
    (["--mass-scale", "-1"], "--mass-scale"),
    (["--state-noise", "1,2,3"], "--state-noise"),
    (["--com-offset", "0,1"], "--com-offset"),
    (["--latency", "nan"], "--latency"),
    (["--friction", "0"], "--friction"),
    (["--random-pushes", "two:3"], "random pushes"),
])
def test_cli_rejects_bad_perturbations(flags, match, capsys):
    assert main(["stand", "--duration", "0.01", "--quiet", "--no-baseline", *flags]) == 2
    assert match in capsys.readouterr().err
