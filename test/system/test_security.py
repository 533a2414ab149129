"""SROS2 keystore of security/make_keystore.py: schemas, grants against the node sources, signatures.

The nodes' names are relative (resolved in their namespace); the grants are for the nodes in the
root namespace, so the names read off the sources are resolved there (`x` -> /x, `~/x` -> /node/x).

The wheels' Fast DDS has no security plugins, so enforcement itself cannot run here; these
tests check everything up to it, and that the wheel path refuses (not ignores) security.
"""

import ast
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
SCHEMAS = REPO / "security" / "schemas"
NODES = REPO / "tray_transport" / "ros"
TRAJECTORY = "rt/scaled_joint_trajectory_controller/joint_trajectory"
# Node source -> (enclave, its config file, if any)
NODE_ENCLAVES = {
    "planner_node.py": ("/tray_transport/planner_node", "planner.yaml"),
    "mock_ur5e_driver_node.py": ("/tray_transport/mock_ur5e_driver_node", "mock_ur5e_driver.yaml"),
    "slip_detector_node.py": ("/tray_transport/slip_detector_node", "slip_detector.yaml"),
    "trainer_node.py": ("/tray_transport/trainer_node", "trainer.yaml"),
    "mic_capture_node.py": ("/tray_transport/mic_capture_node", "mic_capture.yaml"),
    "transport_executor_node.py": ("/tray_transport/transport_executor_node", "transport_executor.yaml"),
    "view_node.py": ("/tray_transport/view_node", None),
}
ACTION_SERVICES, ACTION_TOPICS = ("send_goal", "cancel_goal", "get_result"), ("feedback", "status")
ENCLAVES = [e for e, _ in NODE_ENCLAVES.values()] + ["/tray_transport/operator"]
PARAMETER_SERVICES = (
    "describe_parameters",
    "get_parameter_types",
    "get_parameters",
    "get_type_description",
    "list_parameters",
    "set_parameters",
    "set_parameters_atomically",
)


@pytest.fixture(scope="module")
def keystore(tmp_path_factory):
    path = tmp_path_factory.mktemp("sros2") / "keystore"
    result = subprocess.run(
        [sys.executable, str(REPO / "security" / "make_keystore.py"), str(path), "--domain-id", "42"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    return path


def enclave_dir(keystore: Path, enclave: str) -> Path:
    return keystore / "enclaves" / enclave.lstrip("/")


def grants(keystore: Path) -> dict[str, dict[str, set[str]]]:
    """Per enclave: the DDS topics its permissions allow it to publish and to subscribe."""
    result = {}
    for enclave in ENCLAVES:
        root = ET.parse(enclave_dir(keystore, enclave) / "permissions.xml").getroot()
        result[enclave] = {
            kind: {t.text for t in root.iterfind(f"permissions/grant/allow_rule/{kind}/topics/topic")}
            for kind in ("publish", "subscribe")
        }
    return result


def openssl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["openssl", *args], capture_output=True, timeout=30, check=False)


def xmllint(schema: Path, document: Path) -> subprocess.CompletedProcess:
    if shutil.which("xmllint") is None:
        pytest.fail("xmllint is missing: scripts/setup.sh installs libxml2-utils")
    return subprocess.run(
        ["xmllint", "--noout", "--schema", str(schema), str(document)],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )


def test_keystore_has_the_sros2_layout(keystore):
    needed = (
        "cert.pem",
        "key.pem",
        "identity_ca.cert.pem",
        "permissions_ca.cert.pem",
        "governance.p7s",
        "permissions.p7s",
    )
    for enclave in ENCLAVES:
        folder = enclave_dir(keystore, enclave)
        assert all((folder / name).is_file() for name in needed), enclave
        assert (folder / "key.pem").stat().st_mode & 0o077 == 0, "private key readable by others"
    assert (keystore / "private" / "ca.key.pem").stat().st_mode & 0o077 == 0


def test_documents_validate_against_the_dds_security_schemas(keystore, tmp_path):
    assert xmllint(SCHEMAS / "omg_shared_ca_governance.xsd", keystore / "enclaves" / "governance.xml").returncode == 0
    for enclave in ENCLAVES:
        checked = xmllint(SCHEMAS / "omg_shared_ca_permissions.xsd", enclave_dir(keystore, enclave) / "permissions.xml")
        assert checked.returncode == 0, checked.stderr
    # The schema does reject a malformed grant.
    broken = tmp_path / "broken.xml"
    broken.write_text(
        (enclave_dir(keystore, ENCLAVES[0]) / "permissions.xml")
        .read_text()
        .replace("<default>DENY</default>", "<default>MAYBE</default>")
    )
    assert xmllint(SCHEMAS / "omg_shared_ca_permissions.xsd", broken).returncode != 0


def test_permissions_deny_by_default_for_this_domain_only(keystore):
    for enclave in ENCLAVES:
        root = ET.parse(enclave_dir(keystore, enclave) / "permissions.xml").getroot()
        assert root.find("permissions/grant").get("name") == enclave
        assert root.findtext("permissions/grant/subject_name") == f"CN={enclave}"
        assert root.findtext("permissions/grant/default") == "DENY"
        assert {e.text for e in root.iter("id")} == {"42"}
        assert root.find(".//id_range") is None


def test_only_the_planner_may_publish_the_trajectory(keystore):
    allowed = grants(keystore)
    assert {e for e, g in allowed.items() if TRAJECTORY in g["publish"]} == {"/tray_transport/planner_node"}
    assert {e for e, g in allowed.items() if TRAJECTORY in g["subscribe"]} == {
        "/tray_transport/mock_ur5e_driver_node",
        "/tray_transport/slip_detector_node",
        "/tray_transport/view_node",
        "/tray_transport/operator",
    }
    assert not any("*" in topic for g in allowed.values() for topics in g.values() for topic in topics)


@pytest.mark.parametrize(
    "topic, publisher, subscribers",
    [
        (
            "rt/joint_states",
            "/tray_transport/mock_ur5e_driver_node",
            {
                "/tray_transport/planner_node",
                "/tray_transport/slip_detector_node",
                "/tray_transport/transport_executor_node",
                "/tray_transport/operator",
            },
        ),
        (
            "rt/friction_model",
            {"/tray_transport/trainer_node", "/tray_transport/mock_ur5e_driver_node"},
            {"/tray_transport/planner_node", "/tray_transport/view_node", "/tray_transport/operator"},
        ),
    ],
)
def test_the_state_and_the_models_the_planner_trusts_have_their_publishers(keystore, topic, publisher, subscribers):
    """The planner starts from /joint_states and plans with /friction_model: without DDS security any local
    participant may publish them; with it, only the driver may publish the joint states, and only the trainer
    (learned models) and the mock driver (the simulator's own law, sim_truth) the models."""
    allowed = grants(keystore)
    publishers = {publisher} if isinstance(publisher, str) else publisher
    assert {e for e, g in allowed.items() if topic in g["publish"]} == publishers
    assert {e for e, g in allowed.items() if topic in g["subscribe"]} == subscribers


def _literal(node: ast.AST, defaults: dict[str, str], names: dict[str, str]):
    """The topic or service name an argument of create_* evaluates to, if it can be read off the source."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.Name):
        return names.get(node.id)
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "self":
        if f"self.{node.attr}" in names:
            return names[f"self.{node.attr}"]
    if isinstance(node, ast.Attribute) and node.attr in defaults:  # settings.audio_topic: the settings' default
        return defaults[node.attr]
    if isinstance(node, ast.Attribute) and node.attr == "value" and isinstance(node.value, ast.Call):
        call = node.value  # self.get_parameter("x").value
        if getattr(call.func, "attr", "") == "get_parameter":
            return defaults.get(call.args[0].value)
    if isinstance(node, ast.Call) and getattr(node.func, "attr", "") in ("resolve_topic_name", "resolve_service_name"):
        return _literal(node.args[0], defaults, names)  # self.resolve_topic_name(x): x with remaps applied
    if isinstance(node, ast.Call) and len(node.args) >= 2:  # param("x", "/default", ...)
        return _literal(node.args[1], defaults, names)
    return None


def resolve(name: str, node_name: str, namespace: str = "") -> str:
    """A name as rcl resolves it for node `node_name` in `namespace` ("": the root): `~/x` -> <ns>/node/x,
    `x` -> <ns>/x, `/x` stays."""
    if name.startswith("~/"):
        return f"{namespace}/{node_name}/{name[2:]}"
    return name if name.startswith("/") else f"{namespace}/{name}"


def _imported_names(tree: ast.Module, package_dir: Path) -> dict[str, str]:
    """Module-level string constants imported from the project's own modules (`from tray_transport.x import NAME`)."""
    names = {}
    for statement in tree.body:
        if isinstance(statement, ast.ImportFrom) and (statement.module or "").startswith("tray_transport."):
            source = package_dir.joinpath(*statement.module.split(".")[1:])
            source = source / "__init__.py" if source.is_dir() else source.with_suffix(".py")  # a package or a module
            constants = {
                target.id: assign.value.value
                for assign in ast.parse(source.read_text()).body
                if isinstance(assign, ast.Assign)
                for target in assign.targets
                if isinstance(target, ast.Name)
                and isinstance(assign.value, ast.Constant)
                and isinstance(assign.value.value, str)
            }
            names.update(
                {
                    alias.asname or alias.name: constants[alias.name]
                    for alias in statement.names
                    if alias.name in constants
                }
            )
    return names


def names_in_source(path: Path) -> tuple[str, list[tuple[str, str]]]:
    """(node name, [(create_publisher/create_subscription/create_service/create_client, name as written
    or as its parameter's default)]) read off a node's source."""
    tree = ast.parse(path.read_text())
    defaults, node_name = {}, None
    names = _imported_names(tree, path.resolve().parents[1])
    found = []
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    for call in calls:  # parameter defaults: declare_parameter / param helpers with a string default
        if (
            len(call.args) >= 2
            and all(isinstance(a, ast.Constant) for a in call.args[:2])
            and isinstance(call.args[1].value, str)
        ):
            defaults[call.args[0].value] = call.args[1].value
        if getattr(call.func, "attr", "") == "__init__" and call.args and isinstance(call.args[0], ast.Constant):
            node_name = call.args[0].value
    # Settings dataclass fields (tray_transport.ros.parameters.setting): `audio_topic: str = setting("x", ...)`.
    for field in (n for n in ast.walk(tree) if isinstance(n, ast.AnnAssign) and isinstance(n.value, ast.Call)):
        call = field.value
        if getattr(call.func, "id", "") == "setting" and call.args and isinstance(call.args[0], ast.Constant):
            if isinstance(call.args[0].value, str) and isinstance(field.target, ast.Name):
                defaults[field.target.id] = call.args[0].value
    for assign in (n for n in ast.walk(tree) if isinstance(n, ast.Assign)):
        pairs = [(target, assign.value) for target in assign.targets]
        if isinstance(assign.value, ast.Tuple):  # a, b = x, y
            pairs = [
                (t, v)
                for target in assign.targets
                if isinstance(target, ast.Tuple)
                for t, v in zip(target.elts, assign.value.elts)
            ]
        for target, value_node in pairs:
            if not isinstance(value_node, (ast.Call, ast.Attribute)) or not isinstance(
                target, (ast.Name, ast.Attribute)
            ):
                continue
            value = _literal(value_node, defaults, names)
            if value:
                names[ast.unparse(target)] = value  # a local name or self.<attribute>
    for call in calls:
        kind = getattr(call.func, "attr", "") or getattr(call.func, "id", "")
        if kind == "create_draining_subscription":  # (node, msg_type, topic, ...): a subscription
            kind, topic = "create_subscription", call.args[2]
        elif kind in ("create_publisher", "create_subscription", "create_service", "create_client"):
            topic = call.args[1]
        elif kind in ("ActionServer", "ActionClient", "ThreadSafeActionClient"):  # (node, action_type, name, ...)
            topic = call.args[2]
        else:
            continue
        name = _literal(topic, defaults, names)
        assert name, f"{path.name}: cannot read the name of {ast.unparse(call)}"
        found.append((kind, name))
    return node_name, found


def used_by_source(path: Path, namespace: str = "") -> tuple[str, dict[str, set[str]]]:
    """(node name, {'publish'/'subscribe': DDS topics}) read off a node's source, its names resolved as rcl
    does for the node in `namespace` (the policy's grants are for the root namespace)."""
    node_name, found = names_in_source(path)
    used = {"publish": set(), "subscribe": set()}
    for kind, written in found:
        name = resolve(written, node_name, namespace)
        if kind == "create_publisher":
            used["publish"].add("rt" + name)
        elif kind == "create_subscription":
            used["subscribe"].add("rt" + name)
        elif kind == "create_service":
            used["subscribe"].add(f"rq{name}Request")
            used["publish"].add(f"rr{name}Reply")
        elif kind == "ActionServer":  # as rcl_action names them: <action>/_action/<service or topic>
            used["subscribe"].update(f"rq{name}/_action/{s}Request" for s in ACTION_SERVICES)
            used["publish"].update(f"rr{name}/_action/{s}Reply" for s in ACTION_SERVICES)
            used["publish"].update(f"rt{name}/_action/{t}" for t in ACTION_TOPICS)
        elif kind in ("ActionClient", "ThreadSafeActionClient"):
            used["publish"].update(f"rq{name}/_action/{s}Request" for s in ACTION_SERVICES)
            used["subscribe"].update(f"rr{name}/_action/{s}Reply" for s in ACTION_SERVICES)
            used["subscribe"].update(f"rt{name}/_action/{t}" for t in ACTION_TOPICS)
        else:
            used["publish"].add(f"rq{name}Request")
            used["subscribe"].add(f"rr{name}Reply")
    return node_name, used


@pytest.mark.parametrize("source", list(NODE_ENCLAVES))
def test_permissions_grant_what_the_node_uses(keystore, source):
    enclave, config = NODE_ENCLAVES[source]
    node_name, used = used_by_source(NODES / source)
    allowed = grants(keystore)[enclave]
    for kind in ("publish", "subscribe"):
        missing = used[kind] - allowed[kind]
        assert not missing, f"{enclave} may not {kind} {sorted(missing)}, which {source} does"
    # Topics configured in config/*.yaml (what the launch files pass) are granted too.
    if config:
        configured = yaml.safe_load((REPO / "config" / config).read_text())
        parameters = next(iter(configured.values()))["ros__parameters"]
        for key, topic in parameters.items():
            if key.endswith("_topic"):
                granted = allowed["publish"] | allowed["subscribe"]
                assert {"rt" + resolve(topic, node_name)} & granted, f"{config}: {key} {topic}"
    # Every node serves its parameter services and writes /rosout.
    assert node_name, f"no node name in {source}"
    for service in PARAMETER_SERVICES:
        assert f"rq/{node_name}/{service}Request" in allowed["subscribe"], (enclave, service)
        assert f"rr/{node_name}/{service}Reply" in allowed["publish"], (enclave, service)
    assert {"rt/rosout", "rt/parameter_events"} <= allowed["publish"]


# Global by ROS convention: the same for every namespace, so never prefixed.
GLOBAL_NAMES = {"/rosout", "/parameter_events", "/diagnostics", "/clock"}


def namespaced_policy(namespace: str) -> str:
    """policy.xml for a cell under `namespace`, as its comment says: every topic and service name but the
    global ones prefixed, every profile's ns the namespace, every enclave the cell's own."""
    root = ET.parse(REPO / "security" / "policy.xml").getroot()
    for enclave in root.iter("enclave"):
        enclave.set("path", namespace + enclave.get("path"))
    for profile in root.iter("profile"):
        profile.set("ns", namespace)
    for element in root.iter():
        if element.tag in ("topic", "service", "action") and element.text.strip() not in GLOBAL_NAMES:
            element.text = namespace + element.text.strip()
    return ET.tostring(root, encoding="unicode")


def test_a_namespaced_cells_grants_are_the_policys_prefixed(tmp_path):
    """The recipe of policy.xml's comment gives a cell under /cell1 what its nodes use there, and nothing of
    the root namespace's names but the global ones."""
    policy = tmp_path / "policy_cell1.xml"
    policy.write_text(namespaced_policy("/cell1"))
    keystore = tmp_path / "keystore"
    made = subprocess.run(
        [sys.executable, str(REPO / "security" / "make_keystore.py"), str(keystore), "--policy", str(policy)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert made.returncode == 0, made.stderr
    for source, (enclave, _) in NODE_ENCLAVES.items():
        node_name, used = used_by_source(NODES / source, "/cell1")
        root = ET.parse(enclave_dir(keystore, "/cell1" + enclave) / "permissions.xml").getroot()
        for kind in ("publish", "subscribe"):
            allowed = {t.text for t in root.iterfind(f"permissions/grant/allow_rule/{kind}/topics/topic")}
            missing = used[kind] - allowed
            assert not missing, f"/cell1{enclave} may not {kind} {sorted(missing)}, which {source} does"
            outside = {t for t in allowed if not t[2:].startswith("/cell1/")} - {f"rt{g}" for g in GLOBAL_NAMES}
            assert outside <= {"ros_discovery_info"}, f"/cell1{enclave} is granted names outside /cell1: {outside}"
        assert f"rq/cell1/{node_name}/set_parametersRequest" in {
            t.text for t in root.iterfind("permissions/grant/allow_rule/subscribe/topics/topic")
        }


def test_plan_transport_is_served_by_the_planner_and_called_by_the_operator(keystore):
    allowed = grants(keystore)
    planner, operator = allowed["/tray_transport/planner_node"], allowed["/tray_transport/operator"]
    assert "rq/plan_transportRequest" in planner["subscribe"] and "rr/plan_transportReply" in planner["publish"]
    assert "rq/plan_transportRequest" in operator["publish"] and "rr/plan_transportReply" in operator["subscribe"]
    assert {t for t in operator["publish"] if t.startswith("rt/")} == {"rt/rosout", "rt/parameter_events"}
    others = set(ENCLAVES) - {"/tray_transport/planner_node", "/tray_transport/operator"}
    assert not any("rr/plan_transportReply" in allowed[e]["publish"] for e in others)


def _crlf_to_lf(data: bytes) -> bytes:
    return data.replace(b"\r\n", b"\n")


def test_signatures_and_certificates_verify_against_the_ca(keystore, tmp_path):
    ca = keystore / "public" / "ca.cert.pem"
    signed = [keystore / "enclaves" / "governance.xml"] + [
        enclave_dir(keystore, e) / "permissions.xml" for e in ENCLAVES
    ]
    for document in signed:
        content = tmp_path / "content.xml"
        check = openssl(
            "smime",
            "-verify",
            "-text",
            "-in",
            str(document.with_suffix(".p7s")),
            "-CAfile",
            str(ca),
            "-out",
            str(content),
        )
        assert check.returncode == 0, check.stderr
        assert _crlf_to_lf(content.read_bytes()) == document.read_bytes(), f"{document}: signed content differs"
    for enclave in ENCLAVES:
        folder = enclave_dir(keystore, enclave)
        assert openssl("verify", "-CAfile", str(ca), str(folder / "cert.pem")).returncode == 0
        subject = openssl("x509", "-in", str(folder / "cert.pem"), "-noout", "-subject", "-nameopt", "RFC2253").stdout
        assert subject.decode().strip() == f"subject=CN={enclave}"
        key_public = openssl("pkey", "-in", str(folder / "key.pem"), "-pubout").stdout
        assert key_public == openssl("x509", "-in", str(folder / "cert.pem"), "-noout", "-pubkey").stdout

    # A changed grant under the old signature, and a signature of another CA, are refused.
    planner = enclave_dir(keystore, "/tray_transport/planner_node") / "permissions.p7s"
    tampered = tmp_path / "tampered.p7s"
    tampered.write_bytes(planner.read_bytes().replace(b"<topic>rt/rosout</topic>", b"<topic>rt/rosoux</topic>"))
    assert tampered.read_bytes() != planner.read_bytes()
    assert (
        openssl("smime", "-verify", "-text", "-in", str(tampered), "-CAfile", str(ca), "-out", os.devnull).returncode
        != 0
    )
    other = tmp_path / "other"
    subprocess.run(
        [sys.executable, str(REPO / "security" / "make_keystore.py"), str(other)],
        check=True,
        capture_output=True,
        timeout=60,
    )
    assert (
        openssl(
            "smime",
            "-verify",
            "-text",
            "-in",
            str(planner),
            "-CAfile",
            str(other / "public" / "ca.cert.pem"),
            "-out",
            os.devnull,
        ).returncode
        != 0
    )


PROBE = """
import rclpy
rclpy.init(args=["--ros-args", "--enclave", "/tray_transport/planner_node"])
try:
    rclpy.create_node("planner")
    print("NODE CREATED")
except Exception as error:
    print("NODE REFUSED:", error)
"""


def test_wheel_path_refuses_security_instead_of_ignoring_it(keystore):
    """With ROS_SECURITY_ENABLE=true rcl finds the enclave; the wheels' Fast DDS then refuses the node."""
    env = dict(
        os.environ, ROS_SECURITY_ENABLE="true", ROS_SECURITY_STRATEGY="Enforce", ROS_SECURITY_KEYSTORE=str(keystore)
    )
    run = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=60, check=False
    )
    output = run.stdout + run.stderr
    assert f"Found security directory: {enclave_dir(keystore, '/tray_transport/planner_node')}" in output, output
    if "NODE CREATED" not in output:  # the wheel path (a native Fast DDS with security creates the node)
        assert "doesn't have the security libraries" in output, output


def test_the_drivers_robot_state_broadcaster_is_granted_its_topics(keystore):
    """robot_description, tf_static and tf come from a helper of the driver's (its own module), on the
    driver's participant: the driver's enclave grants them, and only it."""
    _, found = names_in_source(NODES / "robot_state_broadcast.py")
    topics = {"rt" + resolve(name, "mock_ur5e_driver") for kind, name in found if kind == "create_publisher"}
    assert topics == {"rt/robot_description", "rt/tf", "rt/tf_static"}
    allowed = grants(keystore)
    for topic in topics:
        assert {e for e, g in allowed.items() if topic in g["publish"]} == {"/tray_transport/mock_ur5e_driver_node"}
