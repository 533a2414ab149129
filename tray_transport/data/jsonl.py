"""Durable, append-only JSON-lines logs (the slip event log, the collection manifest).

Every append is written and fsynced before it returns, so a record is on disk even if the
process is killed the next instant. An append that fails (a full or read-only disk: OSError)
is undone before the error is raised: the file is truncated back to its size before the write,
so no torn line is left behind and the records before it read back as they were. A line torn
anyway (a crash mid-write, or an undo that failed) is skipped (and counted) when the log is read
back, and the next append starts a line of its own.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


class JsonLinesLog:
    """Appends JSON objects to `path`, one per line, each fsynced before append() returns.

    The file is opened for each append and closed after it, so nothing is held open between
    appends (a file system can be remounted, a failed disk does not leave a broken handle) and
    each append sees the file as it is on disk. The file and its folder are made by the first
    append.
    """

    def __init__(self, path):
        self.path = Path(path)

    def append(self, record: dict) -> None:
        """Write `record` as one line and fsync it; on OSError nothing of it stays in the file."""
        # Python's json writes and reads NaN and Infinity (ground-truth events score inf).
        line = (json.dumps(record) + "\n").encode("utf-8")
        flags = os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC
        try:
            descriptor = os.open(self.path, flags, 0o644)
        except FileNotFoundError:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            descriptor = os.open(self.path, flags, 0o644)
        try:
            size = os.fstat(descriptor).st_size
            if size and os.pread(descriptor, 1, size - 1) != b"\n":  # a torn tail: start a line of our own
                line = b"\n" + line
            try:
                _write_all(descriptor, line)
                os.fsync(descriptor)
            except OSError as error:
                try:  # undo the part that was written: the log ends where it ended before
                    os.ftruncate(descriptor, size)
                    os.fsync(descriptor)
                except OSError as undo_error:
                    error.add_note(f"{self.path} may end in a torn line (skipped when read): {undo_error}")
                raise
        finally:
            os.close(descriptor)

    def close(self) -> None:
        """Nothing is held open between appends; kept so a log can be used like a file."""

    @staticmethod
    def read(path) -> tuple[list[dict], int]:
        """(records, torn lines skipped) of a log file; an absent file is an empty log."""
        path = Path(path)
        if not path.exists():
            return [], 0
        records, torn = [], 0
        # The log is ASCII (json escapes the rest); a damaged byte makes its line torn, not the read fail.
        with open(path, encoding="utf-8", errors="replace") as stream:
            for line in stream:
                try:
                    record = json.loads(line)
                except json.JSONDecodeError:
                    torn += 1
                    continue
                if isinstance(record, dict):
                    records.append(record)
                else:
                    torn += 1
        return records, torn


def _write_all(descriptor: int, data: bytes) -> None:
    """os.write until all of `data` is written (a full disk makes a write short, then raise)."""
    view = memoryview(data)
    while view:
        written = os.write(descriptor, view)
        if written == 0:
            raise OSError(f"wrote 0 of {len(view)} bytes")
        view = view[written:]
