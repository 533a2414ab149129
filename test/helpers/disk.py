"""Real small or read-only file systems for tests of what a full or read-only disk does.

A tmpfs of a few pages is mounted (we run as root in the test containers; the tests skip, saying
why, where mounting is not permitted). Read-only is a remount of that tmpfs: chmod does not stop
root, a read-only mount does (each helper checks that a write really fails).
"""

from __future__ import annotations

import contextlib
import errno
import os
import subprocess
import time
import uuid
from pathlib import Path

import pytest

PAGE = os.sysconf("SC_PAGE_SIZE")


def _mount(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["mount", *args], capture_output=True, text=True)


@contextlib.contextmanager
def small_tmpfs(directory: Path, size: str = "64k"):
    """A tmpfs of `size` mounted on `directory` (made if absent), unmounted after."""
    directory.mkdir(parents=True, exist_ok=True)
    try:
        result = _mount("-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(directory))
    except FileNotFoundError:
        pytest.skip("no mount command to mount a tmpfs for a full or read-only disk")
    if result.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs to test a full or read-only disk (needs root): {result.stderr.strip()}")
    try:
        yield directory
    finally:
        subprocess.run(["umount", "-l", str(directory)], check=False)


def remount(directory: Path, read_only: bool, timeout: float = 30.0) -> None:
    """Remount the tmpfs on `directory` read-only or read-write, and check that writes fail or work.

    A read-only remount is refused (busy) while a file on it is open for writing: the trainer
    opens its log only for each append, so this waits for the one in flight, if any.
    """
    deadline = time.monotonic() + timeout
    while (result := _mount("-o", "remount," + ("ro" if read_only else "rw"), str(directory))).returncode != 0:
        assert time.monotonic() < deadline, f"cannot remount {directory}: {result.stderr}"
        time.sleep(0.1)
    probe = directory / f".probe-{uuid.uuid4().hex}"
    try:
        probe.write_bytes(b"x")
    except OSError as error:
        assert read_only and error.errno == errno.EROFS, error
    else:
        probe.unlink()
        assert not read_only, f"{directory} takes writes after a read-only remount"


def fill(directory: Path) -> Path:
    """Write a file in `directory` until its file system is full; returns it (delete it for space)."""
    filler = directory / "filler"
    with open(filler, "wb", buffering=0) as stream:
        try:
            while True:
                stream.write(b"\0" * PAGE)
        except OSError as error:
            assert error.errno == errno.ENOSPC, error
    probe = directory / f".probe-{uuid.uuid4().hex}"
    try:
        with pytest.raises(OSError, match="No space"), open(probe, "wb", buffering=0) as stream:
            stream.write(b"\0" * PAGE)
    finally:
        probe.unlink(missing_ok=True)
    return filler
