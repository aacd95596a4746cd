"""Local safety (issue 12): --serve never streams to a foreign listener; the caches are per user,
content addressed and never written through a symlink."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from uvs import _cache
from uvs.robots import GEN3_LOCKED, gen3_urdf
from uvs.sim.marker import marker_texture_png
from uvs.viz import Dashboard


class _Listener:
    """A foreign TCP listener on 127.0.0.1 that counts the bytes it receives."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.received = 0
        self._stop = False
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            conn.settimeout(0.5)
            with conn:
                try:
                    while data := conn.recv(65536):
                        self.received += len(data)
                except OSError:
                    pass

    def close(self) -> None:
        self._stop = True
        self._th.join(2)
        self.sock.close()


def test_serve_refuses_a_port_someone_listens_on():
    foreign = _Listener()
    try:
        with pytest.raises(OSError, match=f"port {foreign.port} on 127.0.0.1 is already in use"):
            Dashboard("serve", grpc_port=foreign.port, web_port=0)
        r = subprocess.run(
            [sys.executable, "-m", "uvs.cli", "demo", "--serve", "--grpc-port", str(foreign.port)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 2, r.stderr
        err = [ln for ln in r.stderr.splitlines() if ln.strip() and "build time" not in ln]
        assert len(err) == 1 and "already in use" in err[0] and "Traceback" not in r.stderr
    finally:
        foreign.close()
    assert foreign.received == 0  # not one byte of the recording went to the foreign listener


def test_serve_with_port_zero_picks_free_ports():
    d = Dashboard("serve", grpc_port=0, web_port=0)
    try:
        assert d.grpc_port > 0 and d.web_port > 0 and d.grpc_port != d.web_port
        assert d.url == f"rerun+http://127.0.0.1:{d.grpc_port}/proxy"
        d.log_scalars(0.0, {"lyapunov/V": 1.0})
        d.flush()
    finally:
        d.close()


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv("UVS_CACHE_DIR", str(root))
    return root


def test_caches_are_per_user_and_private(cache):
    path = Path(gen3_urdf("kinova", locked=GEN3_LOCKED))
    png = marker_texture_png()
    for p in (path, png):
        assert cache in p.parents, p
        assert not p.is_symlink() and p.is_file()
    assert (cache.stat().st_mode & 0o077) == 0  # 0700: nobody else can plant files in it
    # the default location, without the variable, is the per-user cache, not /tmp
    env = {k: v for k, v in os.environ.items() if k != "UVS_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(cache.parent / "xdg")
    out = subprocess.run(
        [sys.executable, "-c", "from uvs._cache import cache_dir; print(cache_dir('urdf'))"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    ).stdout.strip()
    assert out == str(cache.parent / "xdg" / "uvs" / "urdf")


def test_a_planted_symlink_in_the_cache_is_ignored(cache, tmp_path):
    path = Path(gen3_urdf("kinova", locked=GEN3_LOCKED))
    folder = path.parent
    text = path.read_text()
    # an attacker replaces the content-addressed folder by a symlink to their directory
    victim = tmp_path / "victim"
    victim.mkdir()
    for f in folder.iterdir():
        f.unlink()
    folder.rmdir()
    folder.symlink_to(victim, target_is_directory=True)
    again = Path(gen3_urdf("kinova", locked=GEN3_LOCKED))
    assert again == path and not folder.is_symlink() and folder.is_dir()
    assert list(victim.iterdir()) == []  # nothing was written through the link
    assert again.read_text() == text
    # a symlink in place of the file itself is replaced, its target left alone
    target = tmp_path / "target.urdf"
    target.write_text("precious")
    path.unlink()
    path.symlink_to(target)
    again = Path(gen3_urdf("kinova", locked=GEN3_LOCKED))
    assert not again.is_symlink() and again.read_text() == text
    assert target.read_text() == "precious"


def test_a_planted_file_is_not_trusted(cache):
    png = marker_texture_png()
    good = png.read_bytes()
    png.write_bytes(b"\x89PNG planted")  # same name, other content
    assert marker_texture_png() == png and png.read_bytes() == good
    path = Path(gen3_urdf("seed", locked=GEN3_LOCKED))
    good_text = path.read_text()
    path.write_text(good_text.replace("joint_1", "joint_x"))
    assert Path(gen3_urdf("seed", locked=GEN3_LOCKED)).read_text() == good_text


def test_cache_root_writable_by_others_is_refused(cache):
    cache.mkdir(mode=0o700)
    cache.chmod(0o777)
    with pytest.raises(OSError, match="writable by other users"):
        _cache.cache_dir("urdf")
