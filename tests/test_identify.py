"""Offline identification from Python: base parameters, recovery on the Rust plant, Parquet logs,
the CLI, the adaptive comparison, and prediction of held-out torques in PyBullet."""

import importlib.util
import json

import numpy as np
import pytest

import uvs
from uvs import _core
from uvs import identification as ident
from uvs.robots import gen3_robot


@pytest.fixture(scope="module")
def robot():
    return gen3_robot(reduced=True)


@pytest.fixture(scope="module")
def traj(robot):
    # A short design (the default is 300 evaluations): enough excitation for the tests.
    return ident.design_excitation(robot, iterations=60, samples=50)


@pytest.fixture(scope="module")
def rust_log(robot, traj):
    return ident.run_excitation_rust(traj, robot, duration=20.0, damping=0.1)


def test_base_parameters_reproduce_the_regressor(robot):
    bp = ident.base_parameters(robot, friction="none")
    k = bp["projection"]
    assert k.shape == (bp["rank"], 40) and bp["rank"] < 40
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, dq, ddq = rng.normal(size=(3, 4))
        y = robot.regressor(q, dq, dq, ddq)
        pi = rng.normal(size=40)
        yb = y[:, bp["independent"]]
        np.testing.assert_allclose(yb @ (k @ pi), y @ pi, rtol=1e-9, atol=1e-9)


def test_excitation_starts_at_rest_within_limits(robot, traj):
    t = np.linspace(0.0, traj.period_s, 2001)
    q, dq, ddq = traj(t)
    np.testing.assert_allclose(q[0], ident.Q_EXCITE, atol=1e-12)
    np.testing.assert_allclose(dq[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(ddq[0], 0.0, atol=1e-12)
    lim = robot.joint_limits
    finite = np.isfinite(lim[:, 0])
    assert np.all(q[:, finite] > lim[finite, 0]) and np.all(q[:, finite] < lim[finite, 1])
    assert traj.cond < traj.cond_initial and traj.torque_ratio <= 1.0
    # Velocities are the time derivatives of the positions.
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[5:-5], dq[5:-5], atol=2e-4)


def test_noise_free_rust_plant_recovers_base_parameters(robot, rust_log):
    truth = np.concatenate([robot.parameters(), np.full(4, 0.1)])
    res = uvs.identify(rust_log, robot, params_true=truth)
    rel = np.abs(res.beta - res.beta_true) / np.maximum(np.abs(res.beta_true), 1e-9)
    assert rel.max() < 1e-6
    assert res.holdout_error_total < 1e-8 and res.n_holdout > 0
    assert np.isfinite(res.cond) and res.cond > 1
    assert res.physically_consistent == [True] * 4
    np.testing.assert_allclose(res.projection @ res.standard, res.beta, rtol=1e-8, atol=1e-10)
    d = res.to_dict()
    json.dumps(d)  # JSON-ready
    assert d["rank"] == res.rank == len(d["names"])


def test_noisy_torques_standard_errors_cover_the_truth(robot, rust_log):
    truth = np.concatenate([robot.parameters(), np.full(4, 0.1)])
    rng = np.random.default_rng(5)
    sd = 0.01 * np.sqrt(np.mean(rust_log["tau"] ** 2, axis=0))
    z = []
    for _ in range(3):
        noisy = dict(rust_log, tau=rust_log["tau"] + sd * rng.normal(size=rust_log["tau"].shape))
        res = uvs.identify(noisy, robot, stride=2, holdout=0.0, params_true=truth)
        z.append((res.beta - res.beta_true) / res.std_err)
    z = np.concatenate(z)
    assert np.mean(np.abs(z) <= 1.96) >= 0.85
    assert 0.5 < np.mean(z**2) < 1.6


def test_zero_phase_filter_handles_encoder_noise(robot, rust_log):
    # Position noise of 1e-5 rad (velocity 1e-3 rad/s): the raw second difference amplifies it
    # by 1/h² and the estimate is ruined (errors in the regressor bias least squares); after the
    # zero-phase 10 Hz low-pass on q, q̇ and τ alike it is accurate again.
    truth = np.concatenate([robot.parameters(), np.full(4, 0.1)])
    rng = np.random.default_rng(0)
    shape = rust_log["q"].shape
    noisy = dict(
        rust_log,
        q=rust_log["q"] + 1e-5 * rng.normal(size=shape),
        dq=rust_log["dq"] + 1e-3 * rng.normal(size=shape),
    )

    def error(res):
        return np.linalg.norm(res.beta - res.beta_true) / np.linalg.norm(res.beta_true)

    raw = uvs.identify(noisy, robot, params_true=truth)
    filt = uvs.identify(noisy, robot, cutoff_hz=10.0, params_true=truth)
    assert error(raw) > 0.1 and raw.holdout_error_total > 0.05
    assert error(filt) < 1e-3 and filt.holdout_error_total < 1e-3


def test_parquet_round_trip_and_cli(tmp_path, robot, rust_log):
    pytest.importorskip("pyarrow")
    from uvs.cli import main

    phi = np.tile(robot.parameters(), (3, 1)) * np.array([[1.3], [1.1], [1.0]])
    logs = dict(rust_log, phi_t=np.array([0.0, 5.0, 10.0]), phi_hat=phi)
    path = tmp_path / "run.parquet"
    ident.write_parquet(logs, path, {"phi_true": robot.parameters().tolist()})
    back, meta = ident.read_parquet(path)
    for k in ("t", "q", "dq", "tau"):
        np.testing.assert_array_equal(back[k], rust_log[k])
    np.testing.assert_array_equal(back["phi_hat"], phi)
    np.testing.assert_allclose(back["phi_t"], [0.0, 5.0, 10.0])
    assert meta["dof"] == 4
    out = tmp_path / "id.json"
    assert main(["identify", str(path), "--out", str(out), "--stride", "4"]) == 0
    d = json.loads(out.read_text())
    assert d["rank"] == len(d["beta"]) == len(d["std_err"])
    # The last φ̂ row equals the truth (the plant is the URDF with 0.1 damping), so its base
    # projection matches the identified inertial base parameters.
    a = d["adaptive"]
    assert a["relative_distance"] < 0.05
    assert main(["identify", str(tmp_path / "missing.parquet")]) == 2


def test_adaptive_run_logs_phi_hat_and_compares(robot):
    run = ident.run_adaptive("leite-translation", duration=2.0, phi_every=500)
    assert run["phi_hat"].shape == (len(run["phi_t"]), 40)
    np.testing.assert_allclose(run["phi_true"], robot.parameters())
    # The estimate starts 30 % off and moves.
    assert not np.allclose(run["phi_hat"][0], run["phi_true"], rtol=0.1)
    assert not np.array_equal(run["phi_hat"][0], run["phi_hat"][-1])


def test_bad_input_raises_value_error_naming_the_argument(robot, rust_log):
    with pytest.raises(ValueError, match="logs"):
        uvs.identify({"t": rust_log["t"]}, robot)
    with pytest.raises(ValueError, match="holdout"):
        uvs.identify(rust_log, robot, holdout=1.5)
    with pytest.raises(ValueError, match="friction"):
        uvs.identify(rust_log, robot, friction="dry")
    with pytest.raises(ValueError, match="weighting"):
        uvs.identify(rust_log, robot, weighting="sideways")
    with pytest.raises(ValueError, match="phi_hat"):
        uvs.identify(rust_log, robot, phi_hat=np.ones(3))
    with pytest.raises(ValueError, match="q0"):
        ident.design_excitation(robot, q0=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="t"):
        bad = dict(rust_log, t=rust_log["t"] ** 2)
        uvs.identify(bad, robot)
    with pytest.raises(ValueError, match="q"):
        _core.identify_log(
            robot._m, rust_log["t"], rust_log["q"][:, :3], rust_log["dq"], rust_log["tau"]
        )


def test_pybullet_identified_parameters_predict_held_out_torques(robot):
    """Identification before servoing in PyBullet: the built-in gen3-excitation scenario
    (`[trajectory] kind = "excitation"`, the joint-tracking law) run in the lab — the camera only
    looks on (ideal vision: nothing is rendered) — with PyBullet's jointDamping 0.1."""
    pytest.importorskip("pybullet")
    from uvs.lab import run_pybullet

    # the damping is unknown to the law's nominal model: the light wrist then lags by ~2e-2 rad
    over = {"robot": {"damping": 0.1}, "success": {"joint_rms_max": 0.05}}
    sc = uvs.scenarios.load("gen3-excitation", over)
    run_logs, m = run_pybullet(sc, vision="ideal", progress=False, with_logs=True)
    assert m["success"] and m["joints_within_limits"], m["failure_reason"]
    assert m["joint_space"] and m["joint_rms_last"] < 0.05
    logs = {k: run_logs[k] for k in ("t", "q", "dq", "tau")}
    assert logs["t"].size == 20000  # every period (log_every = 1)
    # Noise-free, PyBullet's Featherstone dynamics and the Rust regressor agree to rounding,
    # PyBullet's jointDamping included (identified as viscous friction).
    res = uvs.identify(logs, robot, holdout=0.3)
    assert res.holdout_error_total < 1e-8, res.holdout_error
    friction = res.beta[np.abs(res.projection[:, 40:]).sum(axis=1) > 0]
    np.testing.assert_allclose(friction, 0.1, rtol=1e-6)
    # With 1 % torque measurement noise the identified model predicts the held-out last 6 s to
    # within 2 % (the noise itself is 1 %).
    rng = np.random.default_rng(3)
    sd = 0.01 * np.sqrt(np.mean(logs["tau"] ** 2, axis=0))
    noisy = dict(logs, tau=logs["tau"] + sd * rng.normal(size=logs["tau"].shape))
    res = uvs.identify(noisy, robot, holdout=0.3)
    assert res.holdout_error_total < 0.02, res.holdout_error
    assert np.all(res.holdout_error < 0.02), res.holdout_error


def test_cli_excites_identifies_and_compares_with_a_scenario(tmp_path, capsys):
    pytest.importorskip("pyarrow")
    from uvs.cli import main

    out, log = tmp_path / "id.json", tmp_path / "run.parquet"
    argv = ["identify", "--excite", "rust", "--duration", "10", "--scenario", "leite-translation"]
    argv += ["--scenario-duration", "2", "--save-log", str(log), "--out", str(out)]
    assert main(argv) == 0
    d = json.loads(out.read_text())
    assert d["holdout_error_total"] < 1e-8 and d["adaptive"] is not None
    assert np.max(np.abs(np.array(d["beta"]) - np.array(d["beta_true"]))) < 1e-6
    assert "leite-translation" in capsys.readouterr().out
    back, meta = ident.read_parquet(log)
    assert meta["scenario"] == "leite-translation" and back["phi_hat"].shape[1] == 40
    assert main(["identify"]) == 2


def test_identify_reads_the_logs_of_uvs_run(tmp_path):
    """`uvs run --logs` and `uvs identify` speak the same Parquet: a Rust-plant run's log (every
    10th period) is read and identified, predicting held-out torques well."""
    from uvs.cli import main

    logs = tmp_path / "run.parquet"
    assert (
        main(
            ["run", "leite-translation", "--plant", "rust", "--duration", "6", "--logs", str(logs)]
            + ["--set", "success.rms_px_max=1e9"]  # (exit 0 whatever the tracking: a log is wanted)
        )
        == 0
    )
    back, meta = ident.read_parquet(logs)
    assert back["q"].shape[1] == back["tau"].shape[1] == 4 and meta["dof"] == 4
    out = tmp_path / "id.json"
    assert main(["identify", str(logs), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["holdout_error_total"] < 0.02


def test_identify_before_servoing_with_the_excitation_scenario(tmp_path, capsys):
    """The two commands of docs/identification.md: `uvs run gen3-excitation --plant rust --logs
    run.parquet` (the exciting trajectory tracked within the joint limits, every period logged)
    and `uvs identify run.parquet --out id.json` (the run's own arm and truth, read from the
    log): the base parameters to 1e-6 relative without noise."""
    pytest.importorskip("pyarrow")
    from uvs.cli import main

    logs, mpath, out = tmp_path / "run.parquet", tmp_path / "m.json", tmp_path / "id.json"
    argv = ["run", "gen3-excitation", "--plant", "rust", "--logs", str(logs)]
    assert main(argv + ["--metrics", str(mpath)]) == 0
    m = json.loads(mpath.read_text())
    assert m["success"] and m["joint_space"] and m["joints_within_limits"]
    assert m["torque_within_limits"] and m["saturated_steps"] == 0
    assert m["joint_rms_last"] < 1e-3 and m["rms_px_last"] is None
    assert m["min_joint_margin"] > 0.15  # the trajectory keeps its 0.2 rad margin
    printed = capsys.readouterr().out
    assert "joint_rms_last" in printed and "rms_px_last" not in printed
    assert main(["identify", str(logs), "--out", str(out)]) == 0
    assert "gen3-excitation" in capsys.readouterr().out
    if importlib.util.find_spec("matplotlib") is not None:  # `uvs plot`: q against q_d
        assert main(["plot", str(logs), "--out", str(tmp_path / "fig")]) == 0
        assert (tmp_path / "fig" / "joint_trajectory.png").is_file()
        assert not (tmp_path / "fig" / "image_trajectory.png").exists()
    d = json.loads(out.read_text())
    beta, true = np.array(d["beta"]), np.array(d["beta_true"])
    rel = np.abs(beta - true) / np.maximum(np.abs(true), 1e-3 * np.abs(true).max())
    assert rel.max() < 1e-6, rel.max()
    assert d["holdout_error_total"] < 1e-8 and d["rank"] == 26
    # the designed trajectory is the one the scenario's controller tracks
    ctl = uvs.ScenarioController("gen3-excitation")
    tr = ctl.joint_trajectory()
    assert ctl.joint_space and ctl.points == 0 and tr["a"].shape == (4, 5)
    np.testing.assert_allclose(tr["q0"], ident.Q_EXCITE)
