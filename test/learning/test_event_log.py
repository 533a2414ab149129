"""The slip-event log: durable appends, torn last lines skipped, failed appends undone (a real
full and read-only tmpfs), names bounded."""

import dataclasses
import errno
import math
import os

import pytest

from helpers.disk import PAGE, fill, remount, small_tmpfs
from tray_transport.data.jsonl import JsonLinesLog
from tray_transport.learning.event_log import MAX_NAME_LENGTH, LoggedSlip, SlipLog, check_slip, slip_identity


def event(i, score=4.0):
    return LoggedSlip(
        stamp_ns=i,
        onset_ns=i - 1,
        object_name="cube",
        material="PLA",
        mu_s=0.21,
        speed=0.1 * i,
        acceleration=2.0,
        alpha=0.97,
        score=score,
    )


def test_round_trip_with_infinite_scores_and_a_torn_tail(tmp_path):
    path = tmp_path / "log" / "slips.jsonl"
    log = SlipLog(path)
    for i in range(3):
        log.append(event(i, math.inf if i == 1 else 4.0))
    log.close()
    with open(path, "a", encoding="utf-8") as stream:
        stream.write('{"stamp_ns": 9, "onset_ns"')  # a crash mid-write
    events, torn = SlipLog.read(path)
    assert events == [event(0), event(1, math.inf), event(2)] and torn == 1
    reopened = SlipLog(path)
    reopened.append(event(7))
    reopened.close()
    assert SlipLog.read(path)[0][-1] == event(7)
    assert SlipLog.read(tmp_path / "absent.jsonl") == ([], 0)


def test_an_event_read_back_is_the_same_event_and_another_slip_is_not(tmp_path):
    path = tmp_path / "slips.jsonl"
    log = SlipLog(path)
    log.append(event(5, math.inf))
    log.close()
    (read_back,), _ = SlipLog.read(path)
    assert (
        slip_identity(read_back)
        == slip_identity(event(5, math.inf))
        == slip_identity(dataclasses.replace(event(5), speed=0.9))
    )
    others = [event(6), dataclasses.replace(event(5), onset_ns=3), dataclasses.replace(event(5), object_name="glass")]
    assert len({slip_identity(e) for e in [event(5), *others]}) == 4


# A full or read-only disk -------------------------------------------------------------------------
@pytest.fixture
def tmpfs(tmp_path):
    with small_tmpfs(tmp_path / "tmpfs", "64k") as directory:
        yield directory


def test_an_append_to_a_full_disk_is_undone_and_the_log_takes_appends_again(tmpfs):
    """A record longer than what is left of the log's last page is written in part (a short
    write), then the disk is full: the part is truncated away, the log reads back as before."""
    path = tmpfs / "manifest.jsonl"
    log = JsonLinesLog(path)
    for i in range(3):
        log.append({"id": i})
    before = path.read_bytes()
    slack = PAGE - len(before) % PAGE
    filler = fill(tmpfs)
    big = {"id": 3, "note": "x" * (slack + 100)}  # longer than the slack: a part fits, the rest does not
    with pytest.raises(OSError) as raised:
        log.append(big)
    assert raised.value.errno == errno.ENOSPC
    assert path.read_bytes() == before, "a failed append left part of its line behind"
    assert JsonLinesLog.read(path) == ([{"id": 0}, {"id": 1}, {"id": 2}], 0)
    filler.unlink()
    log.append(big)
    assert JsonLinesLog.read(path) == ([{"id": 0}, {"id": 1}, {"id": 2}, big], 0)


def test_an_append_to_a_read_only_disk_fails_and_one_after_the_remount_lands(tmpfs):
    path = tmpfs / "slips.jsonl"
    log = SlipLog(path)
    log.append(event(1))
    before = path.read_bytes()
    remount(tmpfs, read_only=True)  # the log holds no file open: the remount is not busy
    try:
        with pytest.raises(OSError) as raised:
            log.append(event(2))
        assert raised.value.errno == errno.EROFS
        assert path.read_bytes() == before and SlipLog.read(path) == ([event(1)], 0)
    finally:
        remount(tmpfs, read_only=False)
    log.append(event(2))
    assert SlipLog.read(path) == ([event(1), event(2)], 0)


def test_a_partial_write_that_cannot_be_undone_still_reads_back_and_the_next_starts_a_line(tmp_path, monkeypatch):
    """The undo itself fails (ftruncate refused): the torn part stays, is skipped on reading, and
    the next append starts a line of its own."""
    path = tmp_path / "slips.jsonl"
    log = SlipLog(path)
    log.append(event(1))
    real_write, real_truncate = os.write, os.ftruncate

    def half_then_full(descriptor, data):
        if len(data) > 20:
            return real_write(descriptor, bytes(data[: len(data) // 2]))
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def refuse(descriptor, length):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(os, "write", half_then_full)
    monkeypatch.setattr(os, "ftruncate", refuse)
    with pytest.raises(OSError) as raised:
        log.append(event(2))
    assert raised.value.errno == errno.ENOSPC and "torn line" in " ".join(getattr(raised.value, "__notes__", []))
    monkeypatch.setattr(os, "write", real_write)
    monkeypatch.setattr(os, "ftruncate", real_truncate)
    assert SlipLog.read(path) == ([event(1)], 1)
    log.append(event(3))
    assert SlipLog.read(path) == ([event(1), event(3)], 1)


def test_a_failed_partial_write_is_truncated_away(tmp_path, monkeypatch):
    """The same short write then failure, with the undo working: no torn line at all."""
    path = tmp_path / "slips.jsonl"
    log = SlipLog(path)
    log.append(event(1))
    before = path.read_bytes()
    real_write = os.write
    calls = []

    def half_then_full(descriptor, data):
        calls.append(len(data))
        if len(calls) == 1:
            return real_write(descriptor, bytes(data[: len(data) // 2]))
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "write", half_then_full)
    with pytest.raises(OSError):
        log.append(event(2))
    monkeypatch.setattr(os, "write", real_write)
    assert len(calls) == 2 and path.read_bytes() == before
    log.append(event(2))
    assert SlipLog.read(path) == ([event(1), event(2)], 0)


@pytest.mark.parametrize("field", ["object_name", "material"])
def test_names_longer_than_the_bound_are_refused_naming_the_field(field):
    check_slip(dataclasses.replace(event(1), **{field: "n" * MAX_NAME_LENGTH}))
    with pytest.raises(ValueError, match=f"{field} is {MAX_NAME_LENGTH + 1} characters long"):
        check_slip(dataclasses.replace(event(1), **{field: "n" * (MAX_NAME_LENGTH + 1)}))
