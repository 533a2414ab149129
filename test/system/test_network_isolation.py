"""DDS across two hosts, simulated by two network namespaces joined by a veth pair.

Host A runs the mock driver and planner_node; host B runs probe participants (this file run
as a script). Each host has its own loopback and its own /dev/shm (Fast DDS's shared-memory
transport could otherwise join processes of one machine whatever the network says).

(a) Under the project's settings (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, as
    tray_transport.ros.environment sets) a participant on B, with the same settings or multicasting on
    its subnet, neither sees A's nodes nor reaches the driver's trajectory topic or
    /plan_transport; a probe on A itself (the control) does all three. Nor does a participant
    on B that names A's address in ROS_STATIC_PEERS: LOCALHOST alone would answer it, the
    loopback profile that ros.environment also sets (config/fastdds_loopback_only.xml) does not.
(b) With the multi-host opt-in (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET on both hosts, or
    ROS_STATIC_PEERS=<the other host's address> on both) a planner_node on A plans the paper's
    task for a client on B.

All traffic stays inside the namespaces; they are removed at the end. Needs root and `ip`.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

import pytest

from helpers.ros import NodeProcess
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.environment import LOOPBACK_PROFILE

TRAJECTORY_TOPIC = "/scaled_joint_trajectory_controller/joint_trajectory"  # config/mock_ur5e_driver.yaml
DRIVER_RECEIVED = r"executing a trajectory|trajectory rejected"  # the driver logs one of these per message
WINDOW = 5.0  # s a probe looks for what it must not find (loopback discovery takes < 1 s)


# The probe: a participant that looks at the graph, publishes a trajectory when the driver's
# subscription matches, and calls /plan_transport when it is there. Prints one JSON line.
def probe(wait_s: float, goals: set[str]) -> dict:
    """Watch for `wait_s` s, or until every goal ('published', 'planned', 'node:<name>') is reached."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from tray_transport_interfaces.srv import PlanTransport

    from tray_transport.model.description import PAPER_START_POSITIONS, UR_JOINT_NAMES

    rclpy.init()
    node = rclpy.create_node("isolation_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    publisher = node.create_publisher(
        JointTrajectory, TRAJECTORY_TOPIC, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    )
    client = node.create_client(PlanTransport, "/plan_transport")
    move = JointTrajectory(joint_names=list(UR_JOINT_NAMES))
    target = list(PAPER_START_POSITIONS)
    target[5] += 0.01
    move.points = [JointTrajectoryPoint(positions=target, velocities=[0.0] * 6)]
    move.points[0].time_from_start.sec = 1

    from ros.test_planner_node import paper_request  # the probe runs with test/ on its path

    request = paper_request("coulomb")

    seen = {"nodes": set(), "topics": set(), "trajectory_subscribers": 0, "published": False, "plan": None}
    published_to = 0  # subscribers matched when the trajectory was last published
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        seen["nodes"] |= {name for name, _ in node.get_node_names_and_namespaces()}
        seen["topics"] |= {name for name, _ in node.get_topic_names_and_types()}
        seen["trajectory_subscribers"] = max(seen["trajectory_subscribers"], publisher.get_subscription_count())
        if publisher.get_subscription_count() > published_to:  # a new subscriber: publish again
            published_to = publisher.get_subscription_count()
            publisher.publish(move)
            seen["published"] = True
        if client.service_is_ready() and seen["plan"] is None:
            future = client.call_async(request)
            executor.spin_until_future_complete(future, timeout_sec=60.0)
            response = future.result()
            seen["plan"] = (
                {"answered": False}
                if response is None
                else {
                    "answered": True,
                    "success": response.success,
                    "duration": response.duration,
                    "points": len(response.trajectory.points),
                    "min_friction_margin": response.min_friction_margin,
                    "message": response.message,
                }
            )
        reached = {f"node:{name}" for name in seen["nodes"]}
        reached |= {
            goal for goal, done in (("published", seen["published"]), ("planned", seen["plan"] is not None)) if done
        }
        if goals and goals <= reached:
            break
        executor.spin_once(timeout_sec=0.1)
    end = time.monotonic() + 0.5  # let the reliable writer deliver before the participant goes
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return {k: sorted(v) if isinstance(v, set) else v for k, v in seen.items()}


TEST_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REPO = os.path.dirname(TEST_DIR)


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10, check=False)


class Host:
    """A network namespace with its own /dev/shm; commands started in it see only its network."""

    def __init__(self, namespace: str, address: str, shm_dir: str):
        self.namespace, self.address, self.shm_dir = namespace, address, shm_dir

    def command(self, argv: list[str], env: dict[str, str]) -> list[str]:
        """`argv` run inside this host with `env` changed (a value of None unsets the variable)."""
        settings = [f"{k}={v}" for k, v in env.items() if v is not None]
        unset = [arg for k, v in env.items() if v is None for arg in ("-u", k)]
        return [
            "ip",
            "netns",
            "exec",
            self.namespace,
            "sh",
            "-c",
            'mount --bind "$0" /dev/shm && exec "$@"',
            self.shm_dir,
            "env",
            *unset,
            *settings,
            *argv,
        ]

    def node(self, module: str, *args: str, **env) -> NodeProcess:
        return NodeProcess(self.command([sys.executable, "-m", module, *args], env))

    def probe(self, wait_s: float, goals: tuple[str, ...] = (), **env) -> dict:
        """Run the probe here: what it saw within `wait_s` s, or once it reached `goals`."""
        script = os.path.abspath(__file__)
        run = subprocess.run(
            self.command([sys.executable, script, str(wait_s), ",".join(goals)], env),
            capture_output=True,
            text=True,
            timeout=wait_s + 90,
            cwd=REPO,
            check=False,
            env=dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [TEST_DIR, os.environ.get("PYTHONPATH")]))),
        )
        lines = [line for line in run.stdout.splitlines() if line.startswith("PROBE ")]
        assert run.returncode == 0 and lines, f"probe failed ({run.returncode}):\n{run.stdout}\n{run.stderr}"
        return json.loads(lines[-1][len("PROBE ") :])


@pytest.fixture(scope="module")
def hosts(request):
    """Two namespaces (A, B) joined by a veth pair, 10.200.<n>.1/24 and .2/24; removed at the end."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2)")
    tag = f"tt{os.getpid() % 100000}"
    subnet = f"10.200.{os.getpid() % 250 + 1}"
    names = {"A": f"{tag}a", "B": f"{tag}b"}
    shm_root = tempfile.mkdtemp(prefix=f"{tag}_shm_")

    def remove():
        for name in names.values():
            _ip("netns", "del", name)
        shutil.rmtree(shm_root, ignore_errors=True)

    request.addfinalizer(remove)
    steps = [
        ("netns", "add", names["A"]),
        ("netns", "add", names["B"]),
        ("link", "add", f"{tag}va", "type", "veth", "peer", "name", f"{tag}vb"),
        ("link", "set", f"{tag}va", "netns", names["A"]),
        ("link", "set", f"{tag}vb", "netns", names["B"]),
    ]
    for host, end, last in (("A", "va", "1"), ("B", "vb", "2")):
        steps += [
            ("-n", names[host], "addr", "add", f"{subnet}.{last}/24", "dev", f"{tag}{end}"),
            ("-n", names[host], "link", "set", "lo", "up"),
            ("-n", names[host], "link", "set", f"{tag}{end}", "up"),
        ]
    for step in steps:
        result = _ip(*step)
        if result.returncode != 0:
            pytest.skip(f"cannot set up network namespaces (ip {' '.join(step)}): {result.stderr.strip()}")
    made = {}
    for host, last in (("A", "1"), ("B", "2")):
        shm = os.path.join(shm_root, host)
        os.mkdir(shm)
        made[host] = Host(names[host], f"{subnet}.{last}", shm)
    ping = (
        subprocess.run(
            ["ip", "netns", "exec", names["B"], "ping", "-c", "1", "-W", "2", made["A"].address],
            capture_output=True,
            timeout=10,
            check=False,
        )
        if shutil.which("ping")
        else None
    )
    assert ping is None or ping.returncode == 0, "the veth pair does not carry traffic"
    return made


def received(driver: NodeProcess) -> int:
    """Trajectories the driver has received so far (accepted or rejected)."""
    return sum(1 for line in driver.lines if re.search(DRIVER_RECEIVED, line))


@pytest.fixture(scope="module")
def host_a_default(hosts):
    """Host A with the project's settings (inherited: LOCALHOST, this test's ROS_DOMAIN_ID)."""
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    driver = hosts["A"].node(
        "tray_transport.ros.mock_ur5e_driver_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "mock_ur5e_driver.yaml"),
        "-p",
        "simulate_workcell:=false",
    )
    planner = hosts["A"].node(
        "tray_transport.ros.planner_node", "--ros-args", "--params-file", str(CONFIG_DIR / "planner.yaml")
    )
    try:
        driver.wait_for_line("driver up", timeout=60)
        planner.wait_for_line("serving /plan_transport", timeout=60)
        # Control: on A itself a probe finds the nodes and their topics, drives the driver, gets a plan.
        local = hosts["A"].probe(30.0, goals=("node:planner", "node:mock_ur5e_driver", "published", "planned"))
        assert {"planner", "mock_ur5e_driver"} <= set(local["nodes"]), local
        assert {"/joint_states", "/friction_model"} <= set(local["topics"]), local
        assert local["published"] and local["plan"]["success"], local
        driver.wait_for_line(DRIVER_RECEIVED, timeout=10)
        yield driver, planner
    finally:
        assert planner.stop() == 0 and driver.stop() == 0


def assert_unreachable(remote: dict, node_names: set[str]) -> None:
    assert not node_names & set(remote["nodes"]), remote
    assert remote["trajectory_subscribers"] == 0 and not remote["published"], remote
    assert remote["plan"] is None, remote


def test_project_settings_hide_host_a_from_host_b(hosts, host_a_default):
    driver, _ = host_a_default
    before = received(driver)
    # B with the project's settings, and B with ROS 2's stock setting (multicast on the subnet).
    for settings in ({}, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTRTPS_DEFAULT_PROFILES_FILE": None}):
        remote = hosts["B"].probe(WINDOW, **settings)
        assert_unreachable(remote, {"planner", "mock_ur5e_driver"})
        assert not {"/joint_states", "/friction_model"} & set(remote["topics"]), (settings, remote)  # A's topics
    time.sleep(1.0)
    assert received(driver) == before, "the driver on A received a trajectory from B"


def test_project_settings_keep_out_a_host_that_names_host_a_as_static_peer(hosts, host_a_default):
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(LOOPBACK_PROFILE)  # inherited by A's nodes
    driver, _ = host_a_default
    before = received(driver)
    remote = hosts["B"].probe(
        WINDOW,
        ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
        ROS_STATIC_PEERS=hosts["A"].address,
        FASTRTPS_DEFAULT_PROFILES_FILE=None,
    )
    time.sleep(1.0)
    assert received(driver) == before, f"the driver on A received {received(driver) - before} trajectories from B"
    assert_unreachable(remote, {"planner", "mock_ur5e_driver"})


def test_without_the_loopback_profile_a_static_peer_gets_in(hosts):
    """The control for the test above: LOCALHOST alone is no boundary (why ros.environment sets the profile)."""
    driver = hosts["A"].node(
        "tray_transport.ros.mock_ur5e_driver_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "mock_ur5e_driver.yaml"),
        "-p",
        "simulate_workcell:=false",
        "-r",
        "__node:=unguarded_driver",
        FASTRTPS_DEFAULT_PROFILES_FILE=None,
    )
    try:
        driver.wait_for_line("driver up", timeout=60)
        remote = hosts["B"].probe(
            30.0,
            goals=("node:unguarded_driver",),
            ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
            ROS_STATIC_PEERS=hosts["A"].address,
            FASTRTPS_DEFAULT_PROFILES_FILE=None,
        )
    finally:
        assert driver.stop() == 0
    assert "unguarded_driver" in remote["nodes"], remote


@pytest.mark.parametrize(
    "opt_in",
    [
        {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
        {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "<peer>"},
    ],
    ids=["subnet", "static_peers"],
)
def test_multi_host_opt_in_serves_plans_across_hosts(hosts, host_a_default, opt_in):
    def settings(peer: Host) -> dict[str, str | None]:
        # The opt-in: the variables set, and the loopback profile (which ros.environment sets) left out.
        return {
            **{k: (peer.address if v == "<peer>" else v) for k, v in opt_in.items()},
            "FASTRTPS_DEFAULT_PROFILES_FILE": None,
        }

    _, default_planner = host_a_default
    planner = hosts["A"].node(
        "tray_transport.ros.planner_node",
        "--ros-args",
        "--params-file",
        str(CONFIG_DIR / "planner.yaml"),
        "-r",
        "__node:=remote_planner",
        **settings(hosts["B"]),
    )
    try:
        planner.wait_for_line("serving /plan_transport", timeout=60)
        served_before = len(default_planner.lines)
        remote = hosts["B"].probe(30.0, goals=("planned",), **settings(hosts["A"]))
    finally:
        assert planner.stop() == 0
    plan = remote["plan"]
    assert plan and plan["success"], remote
    assert plan["points"] == 32 and 0.7 < plan["duration"] < 1.3 and plan["min_friction_margin"] >= 0.0, plan
    by_remote = any("planned 'coulomb'" in line for line in planner.lines)
    by_default = any("planned 'coulomb'" in line for line in default_planner.lines[served_before:])
    assert by_remote and not by_default, "the plan did not come from A's opted-in remote_planner"


if __name__ == "__main__":
    print("PROBE " + json.dumps(probe(float(sys.argv[1]), set(filter(None, sys.argv[2].split(","))))), flush=True)
