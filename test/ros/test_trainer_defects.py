"""trainer_node in its own process against a full disk (a real 64 kB tmpfs), a read-only disk (that
tmpfs remounted read-only: chmod does not stop root), a training that cannot fit (mu_s 1e-300) and
slip events with 100 kB names. It keeps running, says so on /diagnostics, leaves no torn line,
logs what it held once the disk takes writes again, publishes only models that validate."""

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import FrictionModel as FrictionModelMsg
from tray_transport_interfaces.msg import SlipEvent
from tray_transport_interfaces.srv import TrainFrictionModel

from helpers.disk import fill, remount, small_tmpfs
from helpers.polling import wait_until
from helpers.ros import NodeProcess, Topic, counters, statuses
from learning.test_learning import samples
from ros.test_trainer_node import call_service, slip_events
from tray_transport.learning.alpha_model import MAX_VALIDATION_RMSE, train_alpha
from tray_transport.learning.event_log import MAX_NAME_LENGTH, SlipLog
from tray_transport.ros.qos import SLIP_EVENTS_TOPIC, slip_events_publisher_qos

LOG = "slip_events.jsonl"


def start_trainer(data_dir):
    process = NodeProcess.module(
        "tray_transport.ros.trainer_node",
        "--ros-args",
        "-p",
        f"data_dir:={data_dir}",
        "-p",
        "epochs:=200",
        "-p",
        "retry_period:=0.5",
        "-p",
        "report_period:=0.5",
    )
    process.wait_for_line("trainer up", timeout=60)
    return process


@pytest.fixture(scope="module")
def diagnostics(ros_node):
    topic = Topic(
        ros_node, DiagnosticArray, "/diagnostics", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    )
    yield topic
    topic.close()


@pytest.fixture
def publisher(ros_node):
    """The detector's QoS (the trainer's transient-local subscription matches no volatile publisher)."""
    publisher = ros_node.create_publisher(SlipEvent, SLIP_EVENTS_TOPIC, slip_events_publisher_qos())
    yield publisher
    ros_node.destroy_publisher(publisher)


def matched(publisher):
    wait_until(lambda: publisher.get_subscription_count() > 0, 30, "the trainer does not subscribe /slip_events")
    return publisher


def wait_for_status(diagnostics, after, condition, what, within=60):
    """The first 'trainer: ...' status from report `after` on that satisfies `condition`."""
    deadline = time.monotonic() + within
    while True:
        found = [s for s in statuses(diagnostics, "trainer", after) if condition(s)]
        if found:
            return found[0]
        last = statuses(diagnostics, "trainer", after)[-1:]
        assert time.monotonic() < deadline, f"{what}; last status: " + (
            f"{last[0].level!r} {last[0].message} {counters(last[0])}" if last else "none"
        )
        time.sleep(0.05)


def numbered(n, first_second=100, seed=5):
    events = list(slip_events(n, seed=seed))
    for i, event in enumerate(events):
        event.header.stamp.sec = first_second + i
    return events


def stamps(log_path):
    events, torn = SlipLog.read(log_path)
    return [e.stamp_ns // 10**9 for e in events], torn


def train(node, **fields):
    request = TrainFrictionModel.Request(name="pla", material="PLA", mu_s=0.21)
    for key, value in fields.items():
        setattr(request, key, value)
    return call_service(node, TrainFrictionModel, "/train_friction_model", request, timeout=120)


def is_error_holding(count, reason):
    return lambda s: (
        s.level == DiagnosticStatus.ERROR
        and int(counters(s)["events_waiting"]) >= count
        and reason in counters(s)["last_write_error"]
    )


def is_ok_with(logged):
    return lambda s: (
        s.level == DiagnosticStatus.OK
        and counters(s)["events_waiting"] == "0"
        and counters(s)["events_in_log"] == str(logged)
        and counters(s)["last_write_error"] == ""
    )


def test_a_full_disk_keeps_the_trainer_up_and_the_events_land_in_order_once_space_returns(
    ros_node, diagnostics, publisher, tmp_path
):
    with small_tmpfs(tmp_path / "data", "64k") as disk:
        trainer = start_trainer(disk)
        try:
            matched(publisher)
            events, log_path = numbered(50), disk / LOG
            for event in events[:10]:
                publisher.publish(event)
            wait_until(lambda: len(SlipLog.read(log_path)[0]) == 10, 30, "the first events were not logged")
            before = log_path.read_bytes()
            filler = fill(disk)
            seen = len(diagnostics.messages)
            # ~200 bytes each: the first few fill the log's last page, the rest find no space.
            for event in events[10:]:
                publisher.publish(event)
            error = wait_for_status(diagnostics, seen, is_error_holding(1, "No space left"), "no ERROR for a full disk")
            assert trainer.alive
            held = int(counters(error)["events_waiting"])
            logged, torn = stamps(log_path)
            content = log_path.read_bytes()
            assert torn == 0 and content.endswith(b"\n") and content.startswith(before), "a torn line or a lost event"
            assert logged == list(range(100, 100 + len(logged))) and len(logged) < 50
            # A model cannot be saved either: refused with the reason, no temporary file left.
            refused = train(ros_node)
            assert not refused.success and "cannot save the model" in refused.message, refused.message
            assert "No space left" in refused.message and list((disk / "models").iterdir()) == []
            assert trainer.alive

            filler.unlink()
            seen = len(diagnostics.messages)
            wait_until(lambda: len(SlipLog.read(log_path)[0]) >= 50, 60, "the held events were not logged")
            ok = wait_for_status(diagnostics, seen, is_ok_with(50), "no OK once the disk has space")
            assert stamps(log_path) == (list(range(100, 150)), 0), "an event lost, logged twice or out of order"
            assert log_path.read_bytes().startswith(content)
            values = counters(ok)
            assert values["events_logged"] == "50" and int(values["failed_writes"]) >= 1
            assert values["events_dropped"] == "0" and values["events_refused"] == "0"
            trained = train(ros_node)
            assert trained.success and trained.model.version == 1, trained.message
            assert trained.model.num_training_samples == 50
            print(
                f"\nfull disk: {len(logged) - 10} events fitted the log's last page, {held} held (ERROR), all 50 "
                f"logged in order once space returned, {values['failed_writes']} failed writes retried"
            )
        finally:
            trainer.stop()


def test_a_read_only_disk_at_start_and_later_keeps_the_trainer_up_and_loses_no_event(
    ros_node, diagnostics, publisher, tmp_path
):
    with small_tmpfs(tmp_path / "data", "256k") as disk:
        remount(disk, read_only=True)  # before the trainer starts: no log, no models folder, none can be made
        seen = len(diagnostics.messages)
        trainer = start_trainer(disk)
        try:
            matched(publisher)
            events, log_path = numbered(15, first_second=200), disk / LOG
            for event in events[:5]:
                publisher.publish(event)
            wait_for_status(diagnostics, seen, is_error_holding(5, "Read-only"), "no ERROR for a read-only disk")
            assert trainer.alive and not log_path.exists()

            seen = len(diagnostics.messages)
            remount(disk, read_only=False)
            wait_for_status(diagnostics, seen, is_ok_with(5), "no OK once the disk is writable")
            assert stamps(log_path) == (list(range(200, 205)), 0)
            for event in events[5:10]:
                publisher.publish(event)
            wait_until(lambda: len(SlipLog.read(log_path)[0]) == 10, 30, "events not logged on the writable disk")

            before = log_path.read_bytes()
            remount(disk, read_only=True)  # while it runs (the log is open only during an append)
            seen = len(diagnostics.messages)
            for event in events[10:]:
                publisher.publish(event)
            wait_for_status(diagnostics, seen, is_error_holding(5, "Read-only"), "no ERROR for a read-only remount")
            refused = train(ros_node)
            assert not refused.success and "cannot save the model" in refused.message, refused.message
            assert "Read-only" in refused.message
            assert trainer.alive and log_path.read_bytes() == before

            seen = len(diagnostics.messages)
            remount(disk, read_only=False)
            wait_for_status(diagnostics, seen, is_ok_with(15), "no OK once the disk is writable again")
            assert stamps(log_path) == (list(range(200, 215)), 0), "an event lost, logged twice or out of order"
            trained = train(ros_node)
            assert trained.success and trained.model.num_training_samples == 15, trained.message
            assert sorted(p.name for p in (disk / "models").iterdir()) == ["pla_v1.pt"]
        finally:
            trainer.stop()


def test_a_model_that_does_not_validate_is_never_published(ros_node, publisher, tmp_path):
    """mu_s 1e-300 makes every alpha ~1e299: no slip is left to fit (each claims more friction than
    Coulomb's), the training is refused and nothing is saved or published; a normal training still is.
    A saved model that fails the check (written by older code) is not republished at start: the version
    before is."""
    data = tmp_path / "data"
    latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    models = Topic(ros_node, FrictionModelMsg, "/friction_model", latched)
    trainer = start_trainer(data)
    try:
        matched(publisher)
        for event in numbered(12):
            publisher.publish(event)
        wait_until(lambda: len(SlipLog.read(data / LOG)[0]) == 12, 30, "events not logged")
        refused = train(ros_node, mu_s=1e-300)
        # every alpha ~1e299 claims more friction than Coulomb's: left out, nothing left to fit
        assert not refused.success and "12 more with alpha above 1.1 left out" in refused.message, refused.message
        assert list((data / "models").iterdir()) == []
        trained = train(ros_node)
        assert trained.success and trained.model.version == 1, trained.message
        assert 0.0 <= trained.model.validation_error <= MAX_VALIDATION_RMSE
        models.wait_for(lambda: any(m.version == 1 for m in models.messages), timeout=30)

        speeds, alphas = samples(20)
        unfit = train_alpha(
            speeds, alphas * 0.21 / 1e-300, name="pla", material="PLA", mu_s=1e-300, version=2, epochs=50
        )
        unfit.save(data / "models" / "pla_v2.pt")
        trainer.stop()
        trainer = start_trainer(data)
        assert "1 saved models republished" in trainer.wait_for_line("trainer up")
        assert "pla_v2.pt" in trainer.wait_for_line("skipping saved model")
        time.sleep(2.0)  # the republished model (transient local) has had time to arrive
        assert models.messages and all(m.version == 1 for m in models.messages)
        assert all(
            math.isfinite(m.validation_error) and m.validation_error <= MAX_VALIDATION_RMSE for m in models.messages
        )
    finally:
        trainer.stop()
        models.close()


def test_slip_events_with_100_kB_names_are_refused_and_do_not_grow_the_log(ros_node, diagnostics, publisher, tmp_path):
    data = tmp_path / "data"
    trainer = start_trainer(data)
    try:
        matched(publisher)
        good = numbered(2, first_second=300)
        publisher.publish(good[0])
        wait_until(lambda: len(SlipLog.read(data / LOG)[0]) == 1, 30, "the first event was not logged")
        size, lines, before = (data / LOG).stat().st_size, len(trainer.lines), len(diagnostics.messages)
        for i, event in enumerate(numbered(100, first_second=400)):
            if i % 2:
                event.material = "m" * 100_000
            else:
                event.object_name = "o" * 100_000
            publisher.publish(event)
        publisher.publish(good[1])  # one writer's samples arrive in order: after it, all 100 were taken
        wait_until(lambda: len(SlipLog.read(data / LOG)[0]) == 2, 60, "the event after the long names was not logged")
        assert (data / LOG).stat().st_size - size < 400, "the log grew by more than one event's line"
        assert stamps(data / LOG) == ([300, 301], 0)
        seen = len(diagnostics.messages)
        report = wait_for_status(diagnostics, seen, lambda s: counters(s)["events_in_log"] == "2", "no report")
        assert counters(report)["events_refused"] == "100"
        reports = statuses(diagnostics, "trainer", before)
        assert any(s.level == DiagnosticStatus.WARN and "refused" in s.message for s in reports)
        warnings = [line for line in trainer.lines[lines:] if "not logging a slip event" in line]
        assert 1 <= len(warnings) < 100, "the warning is not rate-limited"  # 2 s apart
        assert f"at most {MAX_NAME_LENGTH}" in warnings[0] and max(len(w) for w in warnings) < 1000
        assert trainer.alive
    finally:
        trainer.stop()
