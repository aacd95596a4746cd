"""uvs sweep: envelopes, draws and their rejection, determinism across workers and backends,
resume, reports (issue 9)."""

import math
import shutil
import struct
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

import uvs
from uvs import scenarios
from uvs.sweep import (
    WALL_CLOCK_COLUMNS,
    Envelope,
    read_results,
    report,
    run_seed,
    sweep,
    wilson_interval,
)
from uvs.sweep.envelope import Camera, arm_of

SMALL = """
base = "wang-liu-circle"
duration_s = 2.0

[params]
camera.noise_px = { uniform = [0.0, 1.0] }
camera.latency_frames = { choice = [0.0, 1.0, 2.0] }
estimates.camera_error = { uniform = [-0.3, 0.3] }
trajectory.radius_px = { uniform = [30.0, 60.0] }

[geometry]
orbit_rad = { uniform = [0.0, 0.3] }
distance_scale = { uniform = [0.9, 1.1] }
focal_scale = { uniform = [0.9, 1.1] }
start_offset_px = { uniform = [0.0, 10.0] }
"""


def _env_file(tmp_path, text, name="env.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _strip(t):
    """The table without its wall-clock column (the only one that depends on the machine)."""
    return t.drop_columns([c for c in WALL_CLOCK_COLUMNS if c in t.column_names])


def _bits(v):
    return struct.pack("<d", v) if isinstance(v, float) else v


def _identical(a, b):
    """Same columns, types and values bit for bit (NaN equal to NaN), wall clock excepted."""
    a, b = _strip(a), _strip(b)
    assert a.schema.equals(b.schema, check_metadata=True)
    for c in a.column_names:
        assert [_bits(v) for v in a.column(c).to_pylist()] == [
            _bits(v) for v in b.column(c).to_pylist()
        ], c
    return True


# --- envelopes -------------------------------------------------------------------------------


def test_builtin_envelopes_load_and_check():
    for name in scenarios.names():
        if scenarios.load(name)["trajectory"]["kind"] == "excitation":
            # identification before servoing: no image task, no envelope to sweep
            with pytest.raises(ValueError, match="no built-in envelope"):
                Envelope.load(name)
            continue
        env = Envelope.load(name)
        assert env.base["name"] == name
        env.check([env.base["controller"]["kind"]])
        assert env.duration_s == 20.0
        cols = env.param_columns()
        assert "geometry.orbit_rad" in cols and "camera.noise_px" in cols
        # Dropped frames are in the schema now: the default envelopes' draws are applied.
        assert uvs.sweep.schema_supports("camera.drop_rate")
        assert not any("camera.drop_rate" in u for u in env.unapplied)


@pytest.mark.parametrize(
    "params, message",
    [
        ("camera.nosie_px = { uniform = [0.0, 1.0] }", "params.camera.nosie_px: unknown"),
        ("camera.noise_px = { uniform = [1.0, 0.5] }", "impossible range"),
        ("camera.noise_px = { uniform = [-1.0, 0.5] }", "impossible range"),
        ("camera.fov_deg = { log_uniform = [0.0, 10.0] }", "log_uniform needs 0 < lo"),
        ("camera.noise_px = { normal = { mean = 0.5, std = 0.3 } }", "impossible range"),
        ("camera.noise_px = { gaussian = [0.0, 1.0] }", "unknown field"),
        ("camera.up = { uniform = [0.0, 1.0] }", "vector; use scale"),
        ("controller.law = { uniform = [0.0, 1.0] }", "is a string"),
        ("controller.k_xy = { uniform = [1.0, 2.0] }", "none of the controllers"),
        ("estimates.camera_error = { choice = [] }", "non-empty list"),
    ],
)
def test_bad_envelopes_fail_with_one_clear_error_before_any_run(tmp_path, params, message):
    env = _env_file(tmp_path, f'base = "wang-liu-circle"\nduration_s = 2.0\n[params]\n{params}\n')
    out = tmp_path / "r.parquet"
    with pytest.raises(ValueError, match=message):
        sweep(env, n=3, seed=1, out=out)
    assert not out.exists() and not (tmp_path / "r.parquet.parts").exists()


def test_bad_arguments_and_envelope_structure(tmp_path):
    env = _env_file(tmp_path, SMALL)
    out = tmp_path / "r.parquet"
    for kw, msg in [
        ({"n": 0}, "n:"),
        ({"seed": -1}, "seed:"),
        ({"plant": "mujoco"}, "plant:"),
        ({"backend": "slurm"}, "backend:"),
        ({"workers": 0}, "workers:"),
        ({"controllers": "leite"}, "'leite' needs a translation trajectory"),
        ({"controllers": "pid"}, "unknown controller"),
        ({"out": tmp_path / "r.csv"}, "out:"),
    ]:
        args = {"n": 2, "seed": 1, "out": out, **kw}
        with pytest.raises(ValueError, match=msg):
            sweep(env, **args)
    for text, msg in [
        ('base = "nope"\n', "base:"),
        ("base = 'wang-liu-circle'\n[geometry]\ntilt = { uniform = [0, 1] }\n", "geometry: unk"),
        (
            'base = "wang-liu-circle"\n[geometry]\nfocal_scale = { uniform = [-1, 1] }\n',
            "geometry.focal_scale: impossible range",
        ),
        ('base = "wang-liu-circle"\nseeds = 3\n', "unknown top-level"),
    ]:
        with pytest.raises(ValueError, match=msg):
            sweep(_env_file(tmp_path, text, "bad.toml"), n=2, seed=1, out=out)
    with pytest.raises(ValueError, match="no envelope file"):
        sweep("no-such-envelope", n=2, seed=1, out=out)
    assert not out.exists()


# --- draws -----------------------------------------------------------------------------------


def test_draws_are_deterministic_and_independent_per_parameter(tmp_path):
    env = Envelope.load(_env_file(tmp_path, SMALL))
    env.check(["wang-liu"])
    a = env.draw(5, 3, ["wang-liu"])
    b = env.draw(5, 3, ["wang-liu"])
    assert a.values == b.values and a.scenarios == b.scenarios
    assert env.draw(5, 4, ["wang-liu"]).values != a.values
    assert env.draw(6, 3, ["wang-liu"]).values != a.values
    assert a.scenarios["wang-liu"]["seed"] == run_seed(5, 3)
    # Removing a parameter leaves the other draws unchanged (one stream per parameter).
    env2 = Envelope.load(
        _env_file(
            tmp_path, SMALL.replace("camera.noise_px = { uniform = [0.0, 1.0] }\n", ""), "env2.toml"
        )
    )
    env2.check(["wang-liu"])
    c = env2.draw(5, 3, ["wang-liu"])
    assert c.values["trajectory.radius_px"] == a.values["trajectory.radius_px"]
    assert c.values["geometry.orbit_rad"] == a.values["geometry.orbit_rad"]
    # Every drawn value is applied to the scenario.
    sc = a.scenarios["wang-liu"]
    assert sc["camera"]["noise_px"] == a.values["camera.noise_px"]
    assert sc["trajectory"]["radius_px"] == a.values["trajectory.radius_px"]
    assert math.isclose(
        sc["camera"]["latency_s"], a.values["camera.latency_frames"] / sc["camera"]["rate_hz"]
    )
    assert sc["duration_s"] == 2.0
    scenarios.validate(sc)


def test_camera_geometry_orbits_about_the_target(tmp_path):
    text = """base = "wang-liu-circle"
[geometry]
orbit_rad = { uniform = [0.2, 0.5] }
distance_scale = { uniform = [0.8, 1.2] }
focal_scale = { uniform = [0.7, 1.3] }
principal_point_px = { uniform = [-20.0, 20.0] }
start_offset_px = { uniform = [5.0, 30.0] }
"""
    env = Envelope.load(_env_file(tmp_path, text))
    pp = uvs.sweep.schema_supports("camera.cx")
    env.check(["wang-liu"])
    base = env.base
    arm = arm_of(base)
    m = arm.marker_world(arm.q0)
    cam0 = Camera.from_config(base["camera"])
    p0 = np.asarray(base["camera"]["position"])
    for i in range(8):
        d = env.draw(2, i, ["wang-liu"])
        assert d.rejected is None, d.detail
        v = d.values
        c = d.scenarios["wang-liu"]["camera"]
        p = np.asarray(c["position"])
        a, b = p0 - m[0], p - m[0]
        # Distance scaled, direction rotated by the drawn angle about a horizontal axis.
        assert math.isclose(np.linalg.norm(b), v["geometry.distance_scale"] * np.linalg.norm(a))
        cam = Camera.from_config(c)
        # The camera frame turned rigidly by the drawn angle about a horizontal axis.
        rel = cam.r_cw.T @ cam0.r_cw
        ang = math.acos(max(-1.0, min(1.0, (np.trace(rel) - 1) / 2)))
        assert math.isclose(ang, v["geometry.orbit_rad"], rel_tol=1e-9)
        axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
        assert abs(axis[2]) < 1e-9 * np.linalg.norm(axis)
        psi = v["geometry.orbit_axis_rad"]
        assert np.allclose(axis / np.linalg.norm(axis), [math.cos(psi), math.sin(psi), 0])
        # Rigid rotation and scaling about the target: it stays on the same pixel up to zoom
        # about the principal point.
        px0, px = cam0.project(m[:1])[0], cam.project(m[:1])[0]
        ctr0, ctr = np.array([cam0.cx, cam0.cy]), np.array([cam.cx, cam.cy])
        assert np.allclose(px - ctr, (px0 - ctr0) * v["geometry.focal_scale"], atol=1e-6)
        assert math.isclose(cam.fy, cam0.fy * v["geometry.focal_scale"], rel_tol=1e-12)
        assert math.isclose(cam.fx, cam0.fx * v["geometry.focal_scale"], rel_tol=1e-12)
        # The principal point moves by the drawn offsets once the schema has camera.cx/cy.
        dx, dy = v["geometry.cx_offset_px"], v["geometry.cy_offset_px"]
        assert np.allclose(ctr - ctr0, [dx, dy] if pp else [0.0, 0.0])
        assert (("cx" in c) == pp) and (any("principal" in u for u in env.unapplied) != pp)
        # Start offset: the circle's t = 0 point is the drawn distance from the start image.
        tr = d.scenarios["wang-liu"]["trajectory"]
        yd0 = np.array([tr["center_px"][0], tr["center_px"][1] - tr["radius_px"]])
        start = cam.project(m[:1])[0]
        assert math.isclose(
            np.linalg.norm(yd0 - start), v["geometry.start_offset_px"], rel_tol=1e-6, abs_tol=1e-6
        )


def test_leite_roll_turns_the_camera_about_its_optical_axis(tmp_path):
    text = """base = "leite-translation"
[geometry]
roll_rad = { uniform = [-3.14159, 3.14159] }
"""
    env = Envelope.load(_env_file(tmp_path, text))
    env.check(["leite"])
    base_c = env.base["camera"]
    d = env.draw(1, 0, ["leite"])
    c = d.scenarios["leite"]["camera"]
    assert c["position"] == base_c["position"] and c["look_at"] == base_c["look_at"]
    u0, u1 = np.asarray(base_c["up"]), np.asarray(c["up"])
    ang = math.atan2(np.cross(u0, u1) @ np.array([0, 0, -1.0]), u0 @ u1)
    assert math.isclose(abs(ang), abs(d.values["geometry.roll_rad"]), rel_tol=1e-9)


def test_rejections_are_counted_by_cause(tmp_path):
    # Huge circles leave the image; a zoomed camera loses the target; a far smaller area puts
    # the marker out of the arm's reach.
    cases = [
        (
            'base = "wang-liu-circle"\nduration_s = 2.0\n[params]\n'
            "trajectory.radius_px = { uniform = [30.0, 400.0] }\n"
            "trajectory.omega = { choice = [1.5] }\n",
            "path_leaves_image",
        ),
        (
            'base = "wang-liu-circle"\nduration_s = 2.0\n[geometry]\n'
            "focal_scale = { uniform = [1.0, 6.0] }\n",
            "out_of_view",
        ),
        (
            'base = "leite-translation"\nduration_s = 20.0\n[params]\n'
            "trajectory.area_ratio = { uniform = [-0.95, 0.0] }\n",
            "unreachable",
        ),
    ]
    for text, cause in cases:
        env = Envelope.load(_env_file(tmp_path, text, f"{cause}.toml"))
        kinds = [env.base["controller"]["kind"]]
        env.check(kinds)
        got = [env.draw(4, i, kinds) for i in range(24)]
        causes = {d.rejected for d in got}
        assert cause in causes, (cause, causes)
        assert None in causes, cause  # some draws pass
    env = _env_file(tmp_path, cases[0][0], "reject.toml")
    out = tmp_path / "rej.parquet"
    s = sweep(env, n=4, seed=4, out=out, workers=1)
    t = read_results(out)
    status = t.column("status").to_pylist()
    causes = t.column("cause").to_pylist()
    n_rej = sum(x == "rejected" for x in status)
    assert s["accepted"] == 4 and s["draws"] == 4 + n_rej
    assert s["rejected"] == {"path_leaves_image": n_rej} and n_rej > 0
    pairs = zip(causes, status, strict=True)
    assert all(c == "path_leaves_image" for c, x in pairs if x == "rejected")
    md = report(out, tmp_path / "rep").read_text()
    assert f"| rejected: path_leaves_image | {n_rej} |" in md


def test_an_envelope_that_rejects_everything_fails_before_any_run(tmp_path):
    env = _env_file(
        tmp_path, 'base = "wang-liu-circle"\n[geometry]\nfocal_scale = { uniform = [8.0, 9.0] }\n'
    )
    out = tmp_path / "r.parquet"
    with pytest.raises(ValueError, match="all rejected"):
        sweep(env, n=2, seed=1, out=out)
    assert not out.exists() and not (tmp_path / "r.parquet.parts").exists()


# --- runs ------------------------------------------------------------------------------------


def test_a_sweep_row_is_the_run_of_its_scenario(tmp_path):
    """A draw run by the sweep equals `uvs.run_rust` of the same scenario."""
    env = Envelope.load(_env_file(tmp_path, SMALL))
    out = tmp_path / "r.parquet"
    sweep(env, n=2, seed=9, out=out, workers=1)
    t = read_results(out).to_pylist()
    env.check(["wang-liu"])
    for row in t:
        sc = env.draw(9, row["draw_id"], ["wang-liu"]).scenarios["wang-liu"]
        _, m = uvs.run_rust(sc, 2.0)
        for k in ("rms_px_last", "max_px_last", "max_abs_torque", "frames", "steps"):
            assert row[k] == m[k], k
        assert row["status"] == "ok" and row["run_seed"] == sc["seed"]
        # the run's own verdict, not the sweep's
        assert row["success"] == m["success"]
        assert row["failure_reason"] == m["failure_reason"]
        causes = ", ".join(uvs.sweep.failure_causes(m["failure_reason"]))
        assert row["cause"] == (None if m["success"] else causes)


def test_ibvs_uncalibrated_is_the_baseline_with_the_adaptive_laws_wrong_camera(tmp_path):
    """The variant runs the IBVS law on the initial wrong camera the adaptive laws start from;
    the plain "ibvs" stays the calibrated baseline, and the two differ on a draw with an error."""
    env = Envelope.load(_env_file(tmp_path, SMALL))
    names = ["ibvs", "ibvs-uncalibrated"]
    env.check(names)
    d = env.draw(4, 0, names)
    cal, unc = d.scenarios["ibvs"], d.scenarios["ibvs-uncalibrated"]
    assert unc["controller"]["kind"] == "ibvs"
    assert unc["controller"]["camera_estimate"] == "initial-estimate"
    assert cal["controller"].get("camera_estimate", "calibrated") == "calibrated"
    assert {k: v for k, v in unc.items() if k != "controller"} == {
        k: v for k, v in cal.items() if k != "controller"
    }
    unc["estimates"]["camera_error"], unc["estimates"]["camera_rotation_deg"] = 0.3, 10.0
    _, m_cal = uvs.run_rust(cal, 2.0)
    _, m_unc = uvs.run_rust(unc, 2.0)
    assert m_cal["rms_px_last"] != m_unc["rms_px_last"]
    out = tmp_path / "v.parquet"
    sweep(env, n=2, seed=4, out=out, workers=1, controllers=",".join(names))
    assert sorted(set(read_results(out).column("controller").to_pylist())) == names


def test_runs_that_fail_are_rows_not_crashes(tmp_path):
    # A latency beyond the camera queue makes the runner refuse the run: an error row each.
    text = (
        'base = "wang-liu-circle"\nduration_s = 1.0\n[params]\n'
        "camera.latency_frames = { choice = [0.0, 100.0] }\n"
    )
    out = tmp_path / "r.parquet"
    s = sweep(_env_file(tmp_path, text), n=6, seed=2, out=out, workers=2)
    rows = read_results(out).to_pylist()
    assert s["ran"] == 6
    errs = [r for r in rows if r["status"] == "error"]
    oks = [r for r in rows if r["status"] == "ok"]
    assert errs and oks
    for r in errs:
        assert r["camera.latency_frames"] == 100.0
        assert "latency" in r["error"] and r["cause"] == "error" and r["success"] is False
        assert r["rms_px_last"] is None


def test_same_seed_same_parquet_for_any_worker_count_and_paired_controllers(tmp_path):
    env = _env_file(tmp_path, SMALL)
    one, two = tmp_path / "w1.parquet", tmp_path / "w2.parquet"
    s1 = sweep(env, n=6, seed=11, out=one, controllers="wang-liu,ibvs", workers=1, batch_size=3)
    s2 = sweep(env, n=6, seed=11, out=two, controllers=["ibvs", "wang_liu"], workers=2)
    assert s1["ran"] == s2["ran"] == 12
    a, b = pq.read_table(one), pq.read_table(two)
    assert _identical(a, b)
    # Paired: each draw is run by both controllers with the same drawn values and seed.
    rows = a.to_pylist()
    by = {}
    for r in rows:
        by.setdefault(r["draw_id"], []).append(r)
    for rs in by.values():
        assert sorted(r["controller"] for r in rs) == ["ibvs", "wang-liu"]
        assert rs[0]["run_seed"] == rs[1]["run_seed"]
        assert rs[0]["trajectory.radius_px"] == rs[1]["trajectory.radius_px"]
    # Another seed draws other scenarios.
    three = tmp_path / "s.parquet"
    sweep(env, n=2, seed=12, out=three, workers=2)
    assert pq.read_table(three).column("camera.noise_px")[0] != a.column("camera.noise_px")[0]


def test_interrupted_sweep_resumes_with_only_what_is_missing(tmp_path):
    env = _env_file(tmp_path, SMALL)
    full, part = tmp_path / "full.parquet", tmp_path / "part.parquet"
    sweep(env, n=6, seed=3, out=full, workers=2)

    def stop(done):
        if done >= 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as info:
        sweep(env, n=6, seed=3, out=part, workers=2, batch_size=2, on_batch=stop)
    first = info.value.args[0]
    assert first["interrupted"] and 2 <= first["ran"] < 6
    kept = pq.read_table(part)
    assert kept.num_rows == first["ran"]
    s = sweep(env, n=6, seed=3, out=part, workers=2)
    assert s["ran"] == 6 - first["ran"] and s["skipped"] == first["ran"]
    assert _identical(pq.read_table(part), pq.read_table(full))
    # Nothing left to do; more draws or another controller run only the new runs.
    assert sweep(env, n=6, seed=3, out=part)["ran"] == 0
    assert sweep(env, n=8, seed=3, out=part)["ran"] == 2
    s = sweep(env, n=8, seed=3, out=part, controllers="wang-liu,ibvs")
    assert s["ran"] == 8 and s["skipped"] == 8
    # A crash between the merge and the removal of the parts duplicates nothing.
    (tmp_path / "part.parquet.parts").mkdir()
    shutil.copy(part, tmp_path / "part.parquet.parts" / "part-1-000000.parquet")
    assert _identical(read_results(part), pq.read_table(part))
    assert sweep(env, n=8, seed=3, out=part, controllers="wang-liu,ibvs")["ran"] == 0
    # Another envelope or seed into the same file is refused.
    with pytest.raises(ValueError, match="holds another sweep"):
        sweep(env, n=6, seed=4, out=part)


# --- report and CLI --------------------------------------------------------------------------


def test_wilson_interval():
    lo, hi = wilson_interval(8, 10)
    assert math.isclose(lo, 0.4902, abs_tol=1e-4) and math.isclose(hi, 0.9433, abs_tol=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_cli_sweep_and_report(tmp_path):
    env = _env_file(tmp_path, SMALL)
    out = tmp_path / "r.parquet"
    cmd = [sys.executable, "-m", "uvs.cli"]
    r = subprocess.run(
        [
            *cmd,
            "sweep",
            str(env),
            "--n",
            "4",
            "--seed",
            "1",
            "--out",
            str(out),
            "--controllers",
            "wang-liu,ibvs",
            "--workers",
            "2",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "4 draws: 4 accepted" in r.stdout and "8 runs" in r.stdout
    r = subprocess.run(
        [*cmd, "sweep-report", str(out), "--out", str(tmp_path / "rep")],
        capture_output=True,
        text=True,
        check=True,
    )
    md = (tmp_path / "rep" / "report.md").read_text()
    t = read_results(out).to_pylist()
    for kind in ("ibvs", "wang-liu"):
        rs = [x for x in t if x["controller"] == kind]
        k = sum(x["success"] for x in rs)
        lo, hi = wilson_interval(k, len(rs))
        assert f"| {kind} | {len(rs)} | {k} | {k / len(rs):.1%} | [{lo:.1%}, {hi:.1%}] |" in md
    assert "| ibvs | wang-liu | 4 |" in md
    for png in ("success_vs_params.png", "rms_distribution.png", "paired_ibvs_vs_wang-liu.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 1000
    bad = subprocess.run(
        [
            *cmd,
            "sweep",
            str(env),
            "--n",
            "2",
            "--seed",
            "1",
            "--out",
            str(tmp_path / "x.parquet"),
            "--controllers",
            "pid",
        ],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "unknown controller" in bad.stderr


# --- Ray -------------------------------------------------------------------------------------


def test_ray_backend_matches_local_and_survives_a_dying_worker(tmp_path):
    ray = pytest.importorskip("ray")
    from uvs.sweep.ray_backend import start_local

    env = _env_file(tmp_path, SMALL)
    local = tmp_path / "local.parquet"
    sweep(env, n=6, seed=21, out=local, controllers="wang-liu,ibvs", workers=2)
    assert not ray.is_initialized()
    start_local(num_cpus=2)
    try:
        assert [nd["NodeManagerAddress"] for nd in ray.nodes()] == ["127.0.0.1"]
        remote = tmp_path / "ray.parquet"
        marker = tmp_path / "crashed"
        s = sweep(
            env,
            n=6,
            seed=21,
            out=remote,
            controllers="wang-liu,ibvs",
            backend="ray",
            batch_size=4,
            _fault=str(marker),
        )
        assert marker.exists()  # a worker died mid-batch, and its batch was retried
        assert s["ran"] == 12
        assert _identical(pq.read_table(remote), pq.read_table(local))
    finally:
        ray.shutdown()
    assert not ray.is_initialized()


# --- the batch binding and the PyBullet plant ------------------------------------------------


def test_sim_run_batch_equals_single_runs_and_isolates_failures():
    import json

    from uvs import _core
    from uvs.sweep.run import _urdf_text

    sc = scenarios.load("wang-liu-circle")
    urdf = _urdf_text(sc)
    good = [
        json.dumps({**sc, "seed": s, "camera": {**sc["camera"], "noise_px": 0.5}}) for s in (1, 2)
    ]
    bad = json.dumps({**sc, "camera": {**sc["camera"], "latency_s": 10.0}})
    out = _core.sim_run_batch([good[0], bad, good[1]], [urdf] * 3, 0.5, 2)
    assert isinstance(out[1], str) and "latency" in out[1]
    for js, m in zip(good, (out[0], out[2]), strict=True):
        _, alone = _core.sim_run(js, urdf, 0.5)
        for k in ("rms_px_last", "max_px_last", "max_abs_torque", "frames", "steps"):
            assert m[k] == alone[k], k
    assert out[0]["rms_px_last"] != out[2]["rms_px_last"]  # other seed, other noise
    with pytest.raises(ValueError, match=r"scenarios\[1\]"):
        _core.sim_run_batch([good[0], "{}"], [urdf] * 2, 0.5)
    with pytest.raises(ValueError, match="urdfs"):
        _core.sim_run_batch(good, [urdf], 0.5)
    with pytest.raises(ValueError, match="duration"):
        _core.sim_run_batch(good, [urdf] * 2, -1.0)


def test_pybullet_plant_runs_in_worker_processes(tmp_path):
    pytest.importorskip("pybullet")
    text = (
        'base = "wang-liu-circle"\nduration_s = 0.2\n[params]\n'
        "camera.noise_px = { uniform = [0.0, 1.0] }\n"
    )
    out = tmp_path / "pb.parquet"
    s = sweep(_env_file(tmp_path, text), n=2, seed=1, out=out, plant="pybullet", workers=2)
    rows = read_results(out).to_pylist()
    assert s["ran"] == 2 and len(rows) == 2
    for r in rows:
        assert r["status"] == "ok", r["error"]
        assert r["steps"] == 200 and r["frames"] > 0 and math.isfinite(r["rms_px_last"])


def test_python_geometry_of_a_draw_matches_the_rust_plant(tmp_path):
    """The rejection checks see what the Rust plant sees: the drawn camera and the arm's marker
    at the start project to the corners of the first logged step."""
    for base in (
        "leite-translation",
        "wang-liu-circle",
        "gen3-7dof-wang-liu",
        "iiwa-ibvs",
        "arm3-wang-liu",
    ):
        text = f"""base = "{base}"
[geometry]
orbit_rad = {{ uniform = [0.0, 0.5] }}
distance_scale = {{ uniform = [0.8, 1.2] }}
roll_rad = {{ uniform = [-3.0, 3.0] }}
focal_scale = {{ uniform = [0.7, 1.3] }}
principal_point_px = {{ uniform = [-20.0, 20.0] }}
"""
        env = Envelope.load(_env_file(tmp_path, text, f"{base}.toml"))
        kind = env.base["controller"]["kind"]
        env.check([kind])
        accepted = [d for d in (env.draw(8, i, [kind]) for i in range(6)) if d.rejected is None]
        assert len(accepted) >= 3
        for d in accepted[:3]:
            sc = d.scenarios[kind]
            arm = arm_of(sc)
            ours = Camera.from_config(sc["camera"]).project(arm.marker_world(arm.q0))[1:]
            logs, _ = uvs.run_rust(sc, 0.01)
            theirs = np.asarray(logs["corners"])[0].reshape(4, 2)
            assert np.allclose(ours, theirs, atol=1e-6), (base, d.draw_id, ours, theirs)
