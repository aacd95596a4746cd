"""Results a researcher keeps: --logs run.parquet (both plants), run_pybullet's logs, uvs plot."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

import uvs
from uvs.lab import run_pybullet
from uvs.plot import FIGURES
from uvs.results import channel_columns, load_logs, save_logs

CLI = [sys.executable, "-m", "uvs.cli"]


@pytest.fixture(scope="module")
def pybullet_run():
    sc = uvs.scenarios.load("leite-translation")
    logs, m = run_pybullet(sc, duration=0.3, progress=False, vision="ideal", with_logs=True)
    return sc, logs, m


def test_run_pybullet_returns_logs_like_run_rust(pybullet_run):
    sc, logs, m = pybullet_run
    rust_logs, _ = uvs.run_rust(sc, 0.3)
    assert list(logs) == list(rust_logs)  # the same channels, in the same order
    for k in logs:
        assert logs[k].shape[1:] == rust_logs[k].shape[1:], k
        assert len(logs[k]) == len(logs["t"]) == 30
    # the two plants agree at the start of the run (same controller, same initial state)
    np.testing.assert_allclose(logs["q"][:5], rust_logs["q"][:5], atol=1e-4)
    np.testing.assert_allclose(logs["features"][0], rust_logs["features"][0], atol=0.05)
    assert m["steps"] == 300 and m["interrupted"] is False


def test_logs_round_trip_with_named_columns(tmp_path, pybullet_run):
    sc, logs, m = pybullet_run
    path = save_logs(tmp_path / "run.parquet", logs, scenario=sc, metrics=m, plant="pybullet")
    cols = pq.read_schema(path).names
    for c in ("t", "q.joint_1", "q.joint_6", "tau.joint_4", "features.u", "features.area"):
        assert c in cols, c
    assert "estimates.a_perp_1" in cols and "estimates.a_z_3" in cols
    assert "corners.c3.v" in cols and "observer_error.u" in cols
    back, info = load_logs(path)
    assert list(back) == list(logs)
    for k in logs:
        np.testing.assert_array_equal(back[k], logs[k])
    assert info["plant"] == "pybullet" and info["scenario"]["name"] == "leite-translation"
    assert info["metrics"]["steps"] == 300


def test_cli_logs_of_a_rust_run_equal_run_rust(tmp_path):
    path = tmp_path / "rust.parquet"
    r = subprocess.run(
        [*CLI, "run", "wang-liu-circle", "--plant", "rust", "--duration", "0.5", "--logs", path]
        + ["--set", "success.rms_px_max=1e9"],  # (exit 0: judged by a lax criterion)
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    back, info = load_logs(path)
    ref, _ = uvs.run_rust("wang-liu-circle", 0.5)  # the Rust plant is deterministic
    for k in ref:
        np.testing.assert_array_equal(back[k], ref[k])
    assert "estimates.theta_11" in pq.read_schema(path).names
    assert info["plant"] == "rust"


def test_channel_columns():
    assert channel_columns("t", (5,)) == ["t"]
    assert channel_columns("features", (5, 3), "leite") == [
        "features.u",
        "features.v",
        "features.area",
    ]
    assert channel_columns("features", (5, 8), "wang-liu")[:2] == ["features.p0.u", "features.p0.v"]
    assert channel_columns("weird", (5, 2)) == ["weird.0", "weird.1"]


def test_load_logs_refuses_other_files(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        load_logs(tmp_path / "none.parquet")
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"not parquet")
    with pytest.raises(ValueError, match="not a Parquet file"):
        load_logs(junk)
    with pytest.raises(ValueError, match="directory"):
        save_logs(tmp_path / "missing" / "x.parquet", {"t": np.zeros(3)})
    with pytest.raises(ValueError, match="rows"):
        save_logs(tmp_path / "x.parquet", {"t": np.zeros(3), "q": np.zeros((2, 4))})


def test_uvs_plot_writes_the_figures(tmp_path):
    logs_path = tmp_path / "run.parquet"
    logs, m = uvs.run_rust("leite-translation", 2.0)
    save_logs(logs_path, logs, scenario=uvs.scenarios.load("leite-translation"), metrics=m)
    out = tmp_path / "figures"
    r = subprocess.run(
        [*CLI, "plot", logs_path, "--out", out], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    written = sorted(p.stem for p in out.glob("*.png"))
    assert written == sorted(FIGURES)
    assert r.stdout.split() == [str(out / f"{stem}.png") for stem in FIGURES]
    import matplotlib.image as mpimg

    for stem in FIGURES:
        img = mpimg.imread(out / f"{stem}.png")
        assert img.shape[0] > 300 and img.shape[1] > 500
        assert img[..., :3].std() > 0.05  # something is drawn, not a blank canvas
    bad = subprocess.run(
        [*CLI, "plot", tmp_path / "none.parquet", "--out", out], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "no such file" in bad.stderr
