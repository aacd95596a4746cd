"""The operating envelope as a test (issue 10): a fixed-seed 40-draw subset of each adaptive
controller's default envelope on the Rust plant, with the IBVS baseline given the same wrong
camera (``ibvs-uncalibrated``) beside it. The full N = 300 figures are in docs/robustness.md.

The issue's bar is 95 % success for both laws; both meet it over N = 300 (Leite–Lizarralde
98.7 % with the projective camera model R17, Wang & Liu 99.3 %; docs/robustness.md). These
tests pin what is achieved, so that a change that loses it fails: no run stops on an error,
each law beats the baseline given the same wrong camera, each law's success rate stays at the
bar, and Leite's area (its third feature, which no success criterion looks at) is tracked."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from uvs.sweep import read_results, sweep
from uvs.sweep.envelope import ENVELOPE_DIR

N_DRAWS = 40


def _run(tmp_path: Path, envelope, controller: str) -> tuple[list[dict], list[dict]]:
    out = tmp_path / "r.parquet"
    summary = sweep(
        envelope,
        n=N_DRAWS,
        seed=1,
        controllers=f"{controller},ibvs-uncalibrated",
        out=out,
        workers=2,
    )
    assert summary["accepted"] == N_DRAWS
    rows = read_results(out).to_pylist()
    mine = [r for r in rows if r["controller"] == controller]
    base = [r for r in rows if r["controller"] == "ibvs-uncalibrated"]
    assert len(mine) == len(base) == N_DRAWS
    return mine, base


def _rate(rows: list[dict]) -> float:
    return sum(bool(r["success"]) for r in rows) / len(rows)


def _describe(name: str, rows: list[dict]) -> str:
    causes = Counter(
        c.strip() for r in rows if not r["success"] for c in (r["cause"] or "?").split(",")
    )
    return f"{name}: {_rate(rows):.0%} success, failures by cause {dict(causes)}"


def test_leite_succeeds_across_its_default_envelope(tmp_path):
    mine, base = _run(tmp_path, "leite-translation", "leite")
    info = f"{_describe('leite', mine)}; {_describe('ibvs-uncalibrated', base)}"
    assert not [r for r in mine if r["status"] != "ok"], info
    # measured 25/40 at seed 1 under the full criterion (joints within their position and
    # velocity limits; 36/40 on rms and torques alone) with the 0.1-s vision timeout, 29/40 with
    # 0.25 s (215/300 over the full envelope), 30/40 with the integral action R13 (228/300),
    # 36/40 with the per-joint velocity bound R14 and the velocity damper R15 (272/300),
    # 40/40 with the projective camera model R17 (296/300), docs/robustness.md; the bar
    # is 38/40
    assert _rate(mine) >= 0.95, info
    assert _rate(mine) > _rate(base) + 0.3, info
    # The area is tracked: median of the largest relative area error over the last 20 %,
    # measured 0.9 % with R17 (N = 300); R3's former threshold, which damped the area loop at
    # every step, left 9 %.
    area = sorted(r["area_err_rel_last"] for r in mine)
    assert area[len(area) // 2] < 0.03, info


def test_wang_liu_robust_law_never_aborts_across_its_default_envelope(tmp_path):
    text = (ENVELOPE_DIR / "wang-liu-circle.toml").read_text()
    text = text.replace("[params]\n", '[params]\ncontroller.law = { choice = ["robust"] }\n', 1)
    env = tmp_path / "wl-robust.toml"
    env.write_text(text)
    mine, base = _run(tmp_path, env, "wang-liu")
    info = f"{_describe('wang-liu', mine)}; {_describe('ibvs-uncalibrated', base)}"
    assert all(r["status"] == "ok" for r in mine), info
    # measured 40/40 at seed 1 with the trackers started from rest, ξ = 0.9 (R12; 285/300 over
    # the full envelope, docs/robustness.md); 37/40 with the integral action R11 (257/300), 34/40
    # with the offset prior R9a alone, 19/40-class rates before it. The bar is 38/40.
    assert _rate(mine) >= 0.95, info
    assert _rate(mine) > _rate(base) + 0.4, info
