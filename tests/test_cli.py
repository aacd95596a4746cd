"""The CLI's conventions (issue 12): version, stdout/stderr, one summary for both plants, --json,
refused options, output paths and durations checked before a run, Ctrl-C, config errors."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

import uvs
import uvs.lab
from uvs.cli import SUMMARY_KEYS

CLI = [sys.executable, "-m", "uvs.cli"]


def uvs_cli(*args, cwd=None, timeout=120):
    t0 = time.monotonic()
    r = subprocess.run(
        [*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout
    )
    r.seconds = time.monotonic() - t0
    return r


def one_error_line(r) -> str:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "pybullet build time" not in ln]
    assert len(lines) == 1 and lines[0].startswith("uvs: error: "), r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""
    return lines[0]


def test_version():
    r = uvs_cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"uvs {uvs.__version__}"


#: A success criterion every short run meets (the exit status is then 0).
LAX = ["--set", "success.rms_px_max=1e9"]


def test_results_on_stdout_progress_on_stderr_same_summary_for_both_plants(tmp_path):
    rust = uvs_cli("run", "leite-translation", "--plant", "rust", "--duration", "1", *LAX)
    assert rust.returncode == 0, rust.stderr
    assert rust.stderr == ""  # nothing but results
    pyb = uvs_cli("run", "leite-translation", "--plant", "pybullet", "--duration", "0.05", *LAX)
    assert pyb.returncode == 0, pyb.stderr
    assert "real time" in pyb.stderr and "real time" not in pyb.stdout  # progress: stderr
    assert "pybullet build time" not in pyb.stdout  # pybullet's banner is diagnostics too
    for out, plant in ((rust.stdout, "rust"), (pyb.stdout, "pybullet")):
        lines = out.splitlines()
        assert lines[0].startswith(f"leite-translation on the {plant} plant"), out
        rows = [ln.split(None, 2) for ln in lines[1:] if ln.startswith("  ")]
        assert [r[0] for r in rows[: len(SUMMARY_KEYS)]] == [k for k, _ in SUMMARY_KEYS], out
        assert [r[2] for r in rows[: len(SUMMARY_KEYS)]] == [lab for _, lab in SUMMARY_KEYS]
        assert lines[-1].split() == ["success", "yes"], out


def test_a_failed_run_exits_1_and_says_why(tmp_path):
    # 0.5 s of wang-liu-circle does not bring the image error under 1e-6 px
    strict = ["--set", "success.rms_px_max=1e-6"]
    r = uvs_cli("run", "wang-liu-circle", "--plant", "rust", "--duration", "0.5", *strict)
    assert r.returncode == 1, (r.stdout, r.stderr)
    last = r.stdout.splitlines()[-1].split(None, 1)
    assert last[0] == "success" and last[1].startswith("NO: rms_px_last "), r.stdout
    assert last[1].endswith(">= 0.000001 px"), last
    r = uvs_cli("run", "wang-liu-circle", "--plant", "rust", "--duration", "0.5", "--json", *strict)
    assert r.returncode == 1
    m = json.loads(r.stdout)
    assert m["success"] is False and m["failure_reason"].startswith("rms_px_last")
    assert r.stderr.strip() == f"uvs: run failed: {m['failure_reason']}"
    # the same run, judged by a lax criterion, succeeds; usage errors stay 2
    r = uvs_cli("run", "wang-liu-circle", "--plant", "rust", "--duration", "0.5", *LAX)
    assert r.returncode == 0, r.stdout
    assert uvs_cli("run", "wang-liu-circle", "--plant", "rust", "--duration", "-1").returncode == 2


def test_json_output_is_the_metrics(tmp_path):
    r = uvs_cli("run", "wang-liu-circle", "--plant", "rust", "--duration", "0.5", "--json", *LAX)
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    assert m["success"] is True and m["failure_reason"] == "" and m["aborted_at_s"] is None
    assert m["joints_within_limits"] is True and m["min_joint_margin"] > 0
    assert m["events.frames_accepted"] > 0 and m["frames_dropped"] == 0
    assert m["scenario"] == "wang-liu-circle" and m["plant"] == "rust" and m["steps"] == 500
    metrics = tmp_path / "m.json"
    r = uvs_cli(
        "run", "wang-liu-circle", "--plant", "rust", "--duration", "0.5", "--metrics", metrics
    )
    saved = json.loads(metrics.read_text())
    assert saved["steps"] == 500 and saved["rms_px_last"] == pytest.approx(m["rms_px_last"])


@pytest.mark.parametrize(
    "option",
    [
        ["--serve"],
        ["--viewer", "spawn"],
        ["--grpc-port", "0"],
        ["--full-frame"],
        ["--render-worker", "process"],
    ],
)
def test_options_that_do_not_apply_are_refused(option):
    r = uvs_cli("run", "leite-translation", "--plant", "rust", *option)
    line = one_error_line(r)
    assert option[0] in line


def test_bad_output_paths_fail_before_the_run(tmp_path):
    cases = [
        ("--metrics", tmp_path, "is a directory"),
        ("--metrics", tmp_path / "missing" / "m.json", "does not exist"),
        ("--logs", tmp_path / "missing" / "run.parquet", "does not exist"),
        ("--logs", tmp_path / "run.csv", ".parquet"),
        ("--save", tmp_path / "nope" / "run.rrd", "does not exist"),
    ]
    for opt, path, what in cases:
        # a long PyBullet run: had it started, the test would time out
        r = uvs_cli("run", "leite-translation", "--duration", "600", opt, path, timeout=60)
        line = one_error_line(r)
        assert opt in line and what in line, line
    r = uvs_cli("run", "--config", tmp_path, "--plant", "rust")
    assert "is a directory" in one_error_line(r)


@pytest.mark.parametrize("duration", ["1e12", "1e300", "1e7"])
def test_huge_durations_fail_at_once_with_one_line(duration):
    r = uvs_cli("run", "leite-translation", "--plant", "rust", "--duration", duration)
    line = one_error_line(r)
    assert "duration" in line and "at most" in line
    assert r.seconds < 5.0  # interpreter start-up included; the check itself is immediate
    with pytest.raises(ValueError, match="duration"):
        uvs.run_rust("leite-translation", float(duration))


def test_duration_shorter_than_one_period_is_refused():
    r = uvs_cli("run", "leite-translation", "--plant", "rust", "--duration", "1e-9")
    line = one_error_line(r)
    assert "shorter than one control period" in line
    with pytest.raises(ValueError, match="control period"):
        uvs.lab.run_pybullet("leite-translation", duration=1e-9, progress=False)


def test_config_errors_name_file_line_and_key(tmp_path):
    text = Path(uvs.scenarios.path("leite-translation")).read_text()
    lines = text.splitlines()
    robot = lines.index("[robot]")
    bad = tmp_path / "bad.toml"
    bad.write_text("\n".join([*lines[: robot + 1], "fooo = 3", *lines[robot + 1 :]]) + "\n")
    line = one_error_line(uvs_cli("run", "--config", bad, "--plant", "rust"))
    assert f"{bad}:{robot + 2}: robot.fooo: unknown field" in line, line
    assert "line 1 column" not in line
    # a wrong type, in another table
    cam = next(i for i, ln in enumerate(lines) if ln.startswith("rate_hz"))
    lines2 = list(lines)
    lines2[cam] = 'rate_hz = "fast"'
    bad.write_text("\n".join(lines2) + "\n")
    line = one_error_line(uvs_cli("run", "--config", bad, "--plant", "rust"))
    assert f"{bad}:{cam + 1}: camera.rate_hz: invalid type" in line, line
    # a value the schema checks
    line = one_error_line(
        uvs_cli("run", "leite-translation", "--plant", "rust", "--set", "robot.tau_limit=[1, 2]")
    )
    assert "robot.tau_limit" in line and "(override)" in line


def _interrupt(args, tmp_path, after_s: float):
    rrd = tmp_path / "run.rrd"
    p = subprocess.Popen(
        [*CLI, *args, "--save", str(rrd)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    time.sleep(after_s)
    assert p.poll() is None, p.communicate()
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    return p.returncode, time.monotonic() - t0, out, err, rrd


def _verify(rrd: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def _events(rrd: Path) -> list[str]:
    out = []
    for ch in RrdReader(rrd).stream():
        if ch.entity_path == "/events":
            rb = ch.to_record_batch()
            if "TextLog:text" in rb.schema.names:
                out += [x[0] for x in rb.column("TextLog:text").to_pylist() if x]
    return out


def test_sigint_stops_a_pybullet_run_with_partial_results(tmp_path):
    logs = tmp_path / "run.parquet"
    code, dt, out, err, rrd = _interrupt(
        ["run", "leite-translation", "--duration", "600", "--logs", str(logs)], tmp_path, 6.0
    )
    assert code == 130, err
    assert dt < 2.0, dt  # within a control step, plus closing the files
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert "interrupted: partial results" in out
    _verify(rrd)
    assert any("interrupted" in e for e in _events(rrd))
    from uvs.results import load_logs

    data, info = load_logs(logs)
    assert info["metrics"]["interrupted"] is True
    assert 0 < len(data["t"]) and info["metrics"]["steps"] < 600_000


def test_sigint_stops_a_rust_run_with_partial_results(tmp_path):
    logs, metrics = tmp_path / "run.parquet", tmp_path / "m.json"
    args = ["run", "wang-liu-circle", "--plant", "rust", "--duration", "3000"]
    code, dt, out, err, rrd = _interrupt(
        [*args, "--logs", str(logs), "--metrics", str(metrics)], tmp_path, 3.0
    )
    assert code == 130, err
    assert dt < 2.0, dt  # the run stops within a chunk (0.1 s), then the outputs are written
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert "PanicException" not in err
    assert err.strip().splitlines()[-1].startswith("uvs: interrupted at t = "), err
    # the summary of what was simulated, on stdout
    head = out.splitlines()[0]
    assert head.startswith("wang-liu-circle on the rust plant, ") and head.endswith(
        "of 3000 s simulated (interrupted: partial results):"
    ), out
    assert out.splitlines()[-1].split(None, 2)[:2] == ["success", "NO:"], out
    m = json.loads(metrics.read_text())
    assert m["interrupted"] is True and m["success"] is False
    assert 0 < m["steps"] < 3_000_000 and m["simulated_s"] == pytest.approx(m["steps"] * 1e-3)
    assert m["aborted_at_s"] == pytest.approx(m["simulated_s"])
    assert m["failure_reason"].startswith(f"aborted at t = {m['aborted_at_s']:.3f} s: interrupted")
    assert m["rms_px_last"] is None  # stopped long before the last 20 %
    assert m["max_abs_torque"] > 0 and m["frames"] > 0 and m["wall_s"] > 0
    # the logs of every period simulated, up to the interruption
    from uvs.results import load_logs

    data, info = load_logs(logs)
    assert info["plant"] == "rust" and info["metrics"]["interrupted"] is True
    every = uvs.scenarios.load("wang-liu-circle")["log_every"]
    assert len(data["t"]) == -(-m["steps"] // every)
    assert data["t"][0] == 0.0 and data["t"][-1] < m["aborted_at_s"]
    assert np.all(np.isfinite(data["q"])) and data["q"].shape == (len(data["t"]), 4)
    # a valid recording holding the run's series and the interruption
    _verify(rrd)
    assert rrd.stat().st_size > 10_000
    assert any("interrupted" in e for e in _events(rrd))
