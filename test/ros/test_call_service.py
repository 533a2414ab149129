"""driver_client.call_service keeps one client per node and service: a service that answers at once is
answered on every call (a client made per call could lose an immediate answer to discovery), and calls
do not pile up clients. The server is another process (a node's parameter service), as in the cell."""

import time

from rcl_interfaces.srv import GetParameters

from helpers.ros import NodeProcess
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.driver_client import call_service


def test_one_client_per_service_answers_every_immediate_call(ros_node, tmp_path):
    trainer = NodeProcess.module(
        "tray_transport.ros.trainer_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "trainer.yaml"),
        "-p",
        f"data_dir:={tmp_path}",
    )
    try:
        trainer.wait_for_line("trainer up", timeout=60)
        clients_before = len(list(ros_node.clients))
        started = time.monotonic()
        for _ in range(20):
            answer = call_service(
                ros_node, GetParameters, "trainer/get_parameters", GetParameters.Request(names=["epochs"]), timeout=10
            )
            assert answer.values[0].integer_value > 0
        assert len(list(ros_node.clients)) == clients_before + 1
        assert time.monotonic() - started < 10.0  # answered at once, not after a timeout
    finally:
        assert trainer.stop() == 0
