"""The slip-event log: durable appends, torn last lines skipped."""

import dataclasses
import math

from tray_transport.event_log import LoggedSlip, SlipLog, slip_identity


def event(i, score=4.0):
    return LoggedSlip(stamp_ns=i, onset_ns=i - 1, object_name="cube", material="PLA", mu_s=0.21, speed=0.1 * i,
                      acceleration=2.0, alpha=0.97, score=score)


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
    assert slip_identity(read_back) == slip_identity(event(5, math.inf)) == slip_identity(dataclasses.replace(event(5), speed=0.9))
    others = [event(6), dataclasses.replace(event(5), onset_ns=3), dataclasses.replace(event(5), object_name="glass")]
    assert len({slip_identity(e) for e in [event(5), *others]}) == 4
