"""The per-user cache of generated files (derived URDFs, marker textures).

* Location: ``$UVS_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/uvs``, else ``~/.cache/uvs``; the
  directory is created with mode 0700 and must be a directory owned by the current user that
  nobody else can write to, else `cache_dir` raises ``OSError``. Inside it nothing is followed:
  a symlink (or a file) where a cache subdirectory belongs is removed and a real directory made.
* Content addressed: a file's name carries the SHA-256 of its content, and a file found there is
  used only if its content still hashes to that name; anything else (a planted file, a symlink,
  a truncated write) is replaced.
* Atomic: content is written to a fresh temporary file in the same directory and renamed over
  the name (`os.replace` replaces a symlink itself, never writes through it).
"""

from __future__ import annotations

import hashlib
import os
import stat
import tempfile
from pathlib import Path

__all__ = ["cache_dir", "cached_file", "digest"]


def digest(data: bytes) -> str:
    """SHA-256 of ``data``, hex (the content address)."""
    return hashlib.sha256(data).hexdigest()


def _check_root(d: Path) -> None:
    st = os.stat(d)  # the root may be a symlink the user made (e.g. to another disk)
    if not stat.S_ISDIR(st.st_mode):
        raise OSError(f"uvs cache: {d} is not a directory")
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise OSError(f"uvs cache: {d} belongs to another user")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise OSError(f"uvs cache: {d} is writable by other users (chmod 700 it)")


def _private_dir(d: Path) -> Path:
    """The real directory ``d`` inside the cache: anything else found there (a symlink, a file)
    is removed first, never followed."""
    for _ in range(3):
        try:
            os.mkdir(d, 0o700)
        except FileExistsError:
            pass
        st = os.lstat(d)
        if stat.S_ISDIR(st.st_mode) and not stat.S_ISLNK(st.st_mode):
            if hasattr(os, "getuid") and st.st_uid != os.getuid():
                raise OSError(f"uvs cache: {d} belongs to another user")
            return d
        os.unlink(d)  # a planted symlink or file: removed (the link, not its target)
    raise OSError(f"uvs cache: cannot make the directory {d}")


def cache_dir(sub: str | None = None) -> Path:
    """The per-user cache directory (or its subdirectory ``sub``), created if missing."""
    env = os.environ.get("UVS_CACHE_DIR")
    if env:
        root = Path(env)
        root.parent.mkdir(parents=True, exist_ok=True)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
        base.mkdir(parents=True, exist_ok=True)
        root = base / "uvs"
    try:
        os.mkdir(root, 0o700)
    except FileExistsError:
        pass
    _check_root(root)
    d = root
    if sub:
        if "/" in sub or sub in (".", ".."):
            raise ValueError(f"sub: not a plain directory name: {sub!r}")
        d = _private_dir(d / sub)
    return d


def _matches(path: Path, data: bytes) -> bool:
    """True iff ``path`` is a regular file (not a symlink) holding exactly ``data``."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return False
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return False
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read(len(data) + 1) == data
    finally:
        os.close(fd)


def cached_file(directory: Path, name: str, data: bytes) -> Path:
    """``directory/name`` holding ``data``: reused if it already holds exactly ``data`` (and is
    a regular file), else written atomically. ``name`` should carry ``digest(data)``."""
    path = directory / name
    if _matches(path, data):
        return path
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
