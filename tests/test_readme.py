"""Every code block of README.md runs as written (issue 12).

Python blocks run unchanged in a fresh interpreter. Bash blocks run line by line with ``bash -e``
in a scratch directory that links the repository's ``examples``, with three stand-ins on PATH so
that the test takes seconds, not the minutes of a build:

* ``python3.11 -m venv DIR`` makes ``DIR/bin/activate`` (which keeps the stand-ins on PATH),
* ``pip`` and ``maturin`` check their arguments and record them (the real ``maturin build
  --release`` and ``pip install`` of the wheel are what ``scripts/test.sh`` runs before pytest),
* ``uvs`` is the real CLI with every run cut to 0.2 s of simulated time (exit 1, a run that
  does not meet its success criterion, counts as having run).

A block preceded by ``<!-- readme-test: skip (reason) -->`` is not run (only the test command
itself, which would run this test again).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def blocks() -> list[tuple[str, str, int]]:
    """(language, code, line) of every fenced block not marked skip."""
    out = []
    lines = README.read_text().splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if m and m.group(1):
            lang, start = m.group(1), i + 1
            j = start
            while not lines[j].startswith("```"):
                j += 1
            skip = i > 0 and lines[i - 1].startswith("<!-- readme-test: skip")
            if not skip:
                out.append((lang, "\n".join(lines[start:j]), start + 1))
            i = j + 1
        else:
            i += 1
    return out


def test_readme_has_the_expected_blocks():
    langs = [lang for lang, _, _ in blocks()]
    assert langs.count("python") == 1 and langs.count("bash") >= 4
    assert all(lang in ("bash", "python") for lang in langs), langs
    text = README.read_text()
    assert "python3.11 -m venv" in text and "Rust 1.85" in text
    assert "maturin build --release" in text


SHIMS = {
    "python3.11": """#!/usr/bin/env bash
        echo "python3.11 $*" >> "$UVS_README_LOG"
        [ "$1 $2" = "-m venv" ] || { echo "unexpected: python3.11 $*" >&2; exit 9; }
        mkdir -p "$3/bin"
        echo 'export PATH="$UVS_README_SHIMS:$PATH"' > "$3/bin/activate"
    """,
    "pip": """#!/usr/bin/env bash
        echo "pip $*" >> "$UVS_README_LOG"
        [ "$1" = "install" ] || { echo "unexpected: pip $*" >&2; exit 9; }
    """,
    "maturin": """#!/usr/bin/env bash
        echo "maturin $*" >> "$UVS_README_LOG"
        [ "$1 $2" = "build --release" ] || { echo "unexpected: maturin $*" >&2; exit 9; }
    """,
    "uvs": """#!/usr/bin/env bash
        args=()
        skip=0
        for a in "$@"; do
          if [ $skip = 1 ]; then skip=0; continue; fi
          if [ "$a" = "--duration" ]; then skip=1; continue; fi
          args+=("$a")
        done
        case "$1" in
          # a 0.2-s cut of a run cannot meet its [success] criterion: exit 1 is that verdict,
          # not a broken command (usage errors stay 2)
          run|demo) "$UVS_README_PY" -m uvs.cli "${args[@]}" --duration 0.2; rc=$?
                    if [ $rc = 1 ]; then exit 0; fi; exit $rc ;;
          *) exec "$UVS_README_PY" -m uvs.cli "$@" ;;
        esac
    """,
}


@pytest.fixture()
def sandbox(tmp_path):
    shims = tmp_path / "shims"
    shims.mkdir()
    for name, body in SHIMS.items():
        f = shims / name
        f.write_text(textwrap.dedent(body).lstrip())
        f.chmod(0o755)
    work = tmp_path / "work"
    work.mkdir()
    (work / "examples").symlink_to(ROOT / "examples")
    (work / "pyproject.toml").symlink_to(ROOT / "pyproject.toml")
    pybin = Path(sys.executable).parent
    env = dict(os.environ)
    env.update(
        UVS_README_LOG=str(tmp_path / "calls.log"),
        UVS_README_SHIMS=str(shims),
        UVS_README_PY=sys.executable,
        PATH=f"{shims}:{pybin}:{env.get('PATH', '')}",
    )
    return work, env, tmp_path / "calls.log"


@pytest.mark.parametrize(
    "lang, code, line", blocks(), ids=[f"README.md:{ln}" for _, _, ln in blocks()]
)
def test_readme_block_runs(lang, code, line, sandbox):
    work, env, log = sandbox
    if lang == "python":
        r = subprocess.run(
            [sys.executable, "-c", code],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
    else:
        script = "set -euo pipefail\n" + code
        r = subprocess.run(
            ["bash", "-c", script],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
    assert r.returncode == 0, (
        f"README.md:{line}\n{code}\n--- stdout\n{r.stdout}\n--- stderr\n{r.stderr}"
    )
    assert "Traceback" not in r.stderr, r.stderr
    if "uvs demo" in code.split("\n")[0]:
        assert (work / "uvs-demo.rrd").stat().st_size > 0
    if "--logs run.parquet" in code:
        assert (work / "run.parquet").is_file() and len(list((work / "figures").glob("*.png"))) == 5
        assert (work / "run.rrd").is_file() and (work / "m.json").is_file()
    if "pip install ." in code:
        assert "pip install ." in log.read_text()
    if lang == "python":
        assert "tau =" in r.stdout and "rms" in r.stdout
