"""Robustness campaigns (sims.campaign): the plan is a function of the campaign's seed, each
run's command line reproduces it, a small campaign on a local Ray with 2 workers writes its
outputs, records a run that raises and goes on, and resumes without redoing finished runs."""

from __future__ import annotations

import json
import math
import os
import sys

import numpy as np
import pytest

from sims import campaign
from sims.campaign import execute_run, parse_sample, plan_runs, run_argv
from sims.cli import main
from wbc.exceptions import WbcError

SAMPLE = {"mu": (-0.5, 1.0), "push-impulse": (0.0, 20.0), "push-direction": (0.0, 360.0), "push-time": (0.05, 0.05)}
BASE = ["--duration", "0.15"]


def test_plan_is_the_seeds_and_prefix_stable():
    a = plan_runs(3, 5, SAMPLE)
    b = plan_runs(3, 9, SAMPLE)
    assert a == b[:5]  # run i does not depend on the number of runs
    assert plan_runs(4, 5, SAMPLE) != a
    for r in b:
        assert -0.5 <= r["params"]["mu"] <= 1.0 and r["params"]["push-time"] == 0.05
    assert len({r["seed"] for r in b}) == len(b)


def test_run_argv_turns_a_sampled_push_into_its_force():
    argv = run_argv("stand", ["--robot", "g1"], "g1", 7, {"push-impulse": 12.0, "push-direction": 90.0, "push-time": 1.5,
                                                           "mass-scale": 1.05, "state-noise": 2.0})
    push = next(a for a in argv if a.startswith("--push="))
    link, f, dur, start = push[len("--push="):].split(":")
    force = np.array([float(x) for x in f.split(",")])
    assert link == "torso_link" and float(dur) == 0.1 and float(start) == 1.5
    np.testing.assert_allclose(force, [0.0, 120.0, 0.0], atol=1e-12)  # 12 N·s over 0.1 s toward +y
    assert "--mass-scale=1.05" in argv and argv[argv.index("--seed") + 1] == "7"
    assert "--no-baseline" in argv and "--no-replay-timing" in argv
    noise = next(a for a in argv if a.startswith("--state-noise="))
    np.testing.assert_allclose([float(x) for x in noise.split("=")[1].split(",")], 2.0 * np.array(campaign.REAL_SENSORS))


@pytest.mark.parametrize("bad", ["mass-scale", "x=1:0", "x=a:b", "=1:2"])
def test_bad_sample(bad):
    with pytest.raises(WbcError, match="--sample"):
        parse_sample([bad])


def test_campaign_errors_are_clear(tmp_path, capsys):
    assert main(["campaign", "stand", "--runs", "2", "--sample", "nope=0:1", "--out", str(tmp_path / "a")]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["campaign", "stand", "--runs", "2", "--robot", "atlas", "--out", str(tmp_path / "b")]) == 2
    assert "does not parse" in capsys.readouterr().err


def test_without_ray_it_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)
    args = campaign.build_parser().parse_args(["stand", "--runs", "1", "--out", str(tmp_path)])
    with pytest.raises(WbcError, match=r"pip install \.\[distributed\]"):
        campaign._init_ray(args)


def _seed_with_an_error(n):
    """A campaign seed whose first n runs include a negative μ (a run that raises) and at least
    two valid ones: found from the plan itself, so the test does not hang on one seed's draws."""
    for seed in range(100):
        mus = [r["params"]["mu"] for r in plan_runs(seed, n, SAMPLE)]
        if sum(m < 0 for m in mus) == 1 and sum(m > 0 for m in mus) >= 2:
            return seed
    raise AssertionError("no seed")


def test_small_campaign_on_ray_records_errors_and_resumes(tmp_path, capsys):
    out = tmp_path / "camp"
    seed = _seed_with_an_error(3)
    sample = [f"{k}={lo}:{hi}" for k, (lo, hi) in SAMPLE.items()]
    argv = ["campaign", "stand", "--runs", "3", "--workers", "2", "--seed", str(seed), "--sample", *sample, *BASE,
            "--out", str(out)]
    assert main(argv) == 0
    data = json.loads((out / "campaign.json").read_text())
    runs = data["runs"]
    assert [r["index"] for r in runs] == [0, 1, 2]
    plan = plan_runs(seed, 3, SAMPLE)
    for r, p in zip(runs, plan):
        assert r["seed"] == p["seed"] and r["params"] == p["params"]
        if p["params"]["mu"] < 0:  # the run that raised: recorded with its error, not lost
            assert r["status"] == "error" and "mu must be > 0" in r["error"] and not r["success"]
        else:
            assert r["status"] == "done" and r["success"] == (not r["metrics"]["fell"])
            assert r["metrics"]["perturbations"]["random_pushes"] is None
            assert r["niceness"] == os.nice(0)  # the runs at the command's priority, not Ray's +15
    s = data["summary"]
    assert s["runs_error"] == 1 and s["runs_done"] == 2
    for name in ("success_by_bin.md", "push_map.png", "metrics_distribution.png", "metrics.json", "campaign.log",
                 "map_mu_push-impulse.png"):
        assert (out / name).is_file(), name
    table = s["success_by_bin"]["push-impulse"]
    assert sum(b["runs"] for b in table) == 2  # the finished runs, binned
    assert "push-time" not in s["success_by_bin"]  # fixed, not a bin
    err = capsys.readouterr().err
    assert "3/3 runs" in err and "ETA" in err

    # a run's recorded command reproduces it (in this process, without Ray): the same inputs;
    # the QP back-end's last digits depend on the process's memory layout (see sims.replay),
    # so across processes the outcome agrees to round-off (measured: 1e-12 relative), not bitwise
    r = next(r for r in runs if r["status"] == "done")
    again = execute_run(r["command"].split()[3:])
    assert again["status"] == "done" and again["metrics"]["fell"] == r["metrics"]["fell"]
    assert again["metrics"]["perturbations"] == r["metrics"]["perturbations"]
    for key in ("com_error_rms_m", "com_max_excursion_m", "max_friction_use"):
        assert again["metrics"][key] == pytest.approx(r["metrics"][key], rel=1e-9, abs=1e-15)

    # without --resume the folder is protected; with it, only the new runs execute
    assert main(argv) == 2
    assert "--resume" in capsys.readouterr().err
    walls = {r["index"]: r["wall_s"] for r in runs}
    more = list(argv) + ["--resume", "--serial"]
    more[more.index("--runs") + 1] = "4"
    assert main(more) == 0
    data2 = json.loads((out / "campaign.json").read_text())
    assert len(data2["runs"]) == 4
    assert {r["index"]: r["wall_s"] for r in data2["runs"][:3]} == walls  # not redone
    assert "3 already recorded, 1 to run" in capsys.readouterr().err
    assert [r["seed"] for r in data2["runs"]] == [p["seed"] for p in plan_runs(seed, 4, SAMPLE)]
    # another campaign in the same folder is refused
    other = list(more)
    other[other.index("--seed") + 1] = str(seed + 1)
    assert main(other) == 2
    assert "differs in seed" in capsys.readouterr().err


def test_push_sweep_is_a_campaign(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["push-sweep", "--runs", "2", "--impulse-max", "5", "--duration", "0.1", "--push-duration", "0.05",
                 "--serial", "--out", str(out)]) == 0 or pytest.fail(capsys.readouterr().err)
    data = json.loads((out / "campaign.json").read_text())
    assert data["spec"]["behaviour"] == "stand" and data["spec"]["success"] == "feet-flat"
    assert data["spec"]["sample"]["push-impulse"] == [0.0, 5.0]
    assert all(r["status"] == "done" and 0 <= r["params"]["push-impulse"] <= 5 for r in data["runs"])
    assert all(math.isclose(r["params"]["push-duration"], 0.05) for r in data["runs"])


def test_a_worker_that_dies_is_recorded_as_crashed_and_the_rest_go_on():
    """Ray's side replaced by a stand-in whose get() raises for one task, as Ray does when the
    worker running it dies (WorkerCrashedError): the bookkeeping, not Ray, is under test."""

    class Ref:
        def __init__(self, argv):
            self.argv = argv

    class FakeRay:
        def remote(self, **_):
            return lambda fn: type("R", (), {"remote": staticmethod(lambda argv, out: Ref(argv))})

        def wait(self, refs, num_returns):
            return refs[:num_returns], refs[num_returns:]

        def get(self, ref):
            if ref.argv[-1] == "crash":
                raise RuntimeError("The worker died unexpectedly while executing this task.")
            return {"status": "done", "metrics": {"fell": False}, "wall_s": 0.0}

    todo = [{"index": i, "argv": ["stand", "crash" if i == 1 else "ok"]} for i in range(3)]
    got = {}
    campaign.run_on_ray(FakeRay(), todo, lambda run: None, lambda run, res: got.__setitem__(run["index"], res))
    assert sorted(got) == [0, 1, 2]
    assert got[1]["status"] == "crashed" and "worker died" in got[1]["error"]
    assert got[0]["status"] == got[2]["status"] == "done"


def test_resume_runs_a_crashed_run_again(tmp_path, capsys):
    out = tmp_path / "c"
    argv = ["campaign", "stand", "--runs", "2", "--serial", "--sample", "mass-scale=0.95:1.05", "--duration", "0.05",
            "--out", str(out)]
    assert main(argv) == 0
    path = out / "campaign.json"
    data = json.loads(path.read_text())
    data["runs"][1] = {k: data["runs"][1][k] for k in ("index", "seed", "params", "command")}
    data["runs"][1].update(status="crashed", error="WorkerCrashedError", success=False)
    path.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(argv + ["--resume"]) == 0
    assert "1 already recorded, 1 to run" in capsys.readouterr().err
    runs = json.loads(path.read_text())["runs"]
    assert [r["status"] for r in runs] == ["done", "done"]
    assert runs[0]["wall_s"] == data["runs"][0]["wall_s"]


def test_integer_options_are_sampled_as_integers(tmp_path):
    runs = plan_runs(0, 200, {"steps": (2.0, 4.0), "mu": (0.5, 1.0)}, integers={"steps"})
    assert {r["params"]["steps"] for r in runs} == {2, 3, 4}
    args = campaign.build_parser().parse_args(["walk", "--runs", "1", "--sample", "steps=2:4", "--out", str(tmp_path)])
    assert campaign._check_runs(args, [], parse_sample(args.sample)) == ("talos", {"steps"})
    with pytest.raises(WbcError, match="no integer"):
        campaign._check_runs(args, [], {"steps": (2.2, 2.8)})


def test_a_run_whose_worker_process_dies_is_recorded_as_crashed_on_ray(tmp_path, monkeypatch, capsys):
    """A real Ray worker dies inside a run (the test hook ``EXIT_SEEDS_ENV``: ``os._exit`` in the
    worker executing run 1): that run is recorded ``crashed``, the campaign finishes the other
    (run 0, on the other worker) and ``--resume`` (here serial, the hook off) runs the crashed
    one again."""
    out = tmp_path / "die"
    argv = ["campaign", "stand", "--runs", "2", "--workers", "2", "--seed", "5", "--duration", "0.05", "--out", str(out)]
    doomed = plan_runs(5, 2, {})[1]["seed"]
    monkeypatch.setenv(campaign.EXIT_SEEDS_ENV, str(doomed))  # the local Ray's workers inherit it
    assert main(argv) == 0
    data = json.loads((out / "campaign.json").read_text())
    status = [r["status"] for r in data["runs"]]
    assert status == ["done", "crashed"], data["runs"][1].get("error")
    assert not data["runs"][1]["success"] and data["runs"][1]["error"]
    assert data["summary"]["runs_crashed"] == 1 and data["summary"]["runs_done"] == 1
    monkeypatch.delenv(campaign.EXIT_SEEDS_ENV)
    capsys.readouterr()
    assert main(argv + ["--resume", "--serial"]) == 0
    assert "1 already recorded, 1 to run" in capsys.readouterr().err
    assert [r["status"] for r in json.loads((out / "campaign.json").read_text())["runs"]] == ["done"] * 2


def _free_ports(n):
    import socket

    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def test_a_campaign_on_a_ray_cluster_through_its_client_address(tmp_path):
    """``--address ray://HOST:PORT``: a Ray head started here (its own temp dir and ports, its
    workers importing this tree), the campaign connected to it through Ray Client; the head is
    stopped after (its process group, not ``ray stop``, which would stop every Ray on the machine)."""
    import os
    import signal
    import socket
    import subprocess
    import time
    from pathlib import Path

    root = str(Path(campaign.__file__).resolve().parent.parent)
    gcs, client, dash_listen, dash_grpc, metrics, env_agent = _free_ports(6)
    temp = Path("/tmp") / f"rayt{os.getpid()}"  # Ray's socket paths must stay short
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep),
           "RAY_USAGE_STATS_ENABLED": "0"}
    head = subprocess.Popen(["ray", "start", "--head", "--block", f"--port={gcs}", f"--ray-client-server-port={client}",
                             "--num-cpus=2", "--include-dashboard=false", f"--dashboard-agent-listen-port={dash_listen}",
                             f"--dashboard-agent-grpc-port={dash_grpc}", f"--metrics-export-port={metrics}",
                             f"--runtime-env-agent-port={env_agent}", f"--temp-dir={temp}", "--disable-usage-stats"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", client), timeout=1).close()
                break
            except OSError:
                if head.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError("the Ray head did not start: " + head.stdout.read().decode()[-2000:]) from None
                time.sleep(0.5)
        out = tmp_path / "client"
        argv = ["campaign", "stand", "--runs", "2", "--seed", "3", "--duration", "0.05", "--address",
                f"ray://127.0.0.1:{client}", "--keep-runs", "--out", str(out)]
        for attempt in range(3):
            try:
                assert main(argv + (["--resume"] if attempt else [])) == 0
                break
            except ConnectionAbortedError:
                # the head's per-client server ("Starting Ray client server failed") does not always
                # start on a loaded machine (about one connection in two here): connect again
                import ray

                ray.shutdown()
                if attempt == 2:
                    raise
        data = json.loads((out / "campaign.json").read_text())
        assert [r["status"] for r in data["runs"]] == ["done", "done"], [r.get("error") for r in data["runs"]]
        assert [r["seed"] for r in data["runs"]] == [p["seed"] for p in plan_runs(3, 2, {})]
        for r in data["runs"]:  # each run wrote its folder (the head's workers are on this machine)
            assert (out / "runs" / f"{r['index']:04d}" / "metrics.json").is_file()
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        try:
            head.wait(timeout=5)  # its orderly shutdown takes tens of seconds under load: then killed
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()
        import shutil

        shutil.rmtree(temp, ignore_errors=True)
