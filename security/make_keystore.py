#!/usr/bin/env python3
"""Create an SROS2 keystore for the tray_transport nodes with openssl (no sros2 needed).

    python3 security/make_keystore.py KEYSTORE [--policy security/policy.xml] [--domain-id N] [--days 3650]

Does what `ros2 security create_keystore` + `create_enclave` + `create_permission` do, with
the same layout (so ROS_SECURITY_KEYSTORE=KEYSTORE works with rcl on a native install):

    KEYSTORE/public/ca.cert.pem           the one CA (ECDSA P-256, self-signed), also named
                                          identity_ca.cert.pem and permissions_ca.cert.pem
    KEYSTORE/private/ca.key.pem           its key (mode 600), likewise identity_/permissions_ca.key.pem
    KEYSTORE/enclaves/governance.xml/.p7s the domain governance, signed by the CA (S/MIME)
    KEYSTORE/enclaves/<enclave>/          cert.pem (CN=<enclave>, signed by the CA), key.pem,
                                          identity_ca.cert.pem, permissions_ca.cert.pem,
                                          governance.p7s, permissions.xml and permissions.p7s

Governance (as sros2's default): authenticated participants only, join access control,
discovery and liveliness encrypted, RTPS signed; every topic read- and write-access
controlled, data and metadata encrypted. Permissions: one grant per enclave of the policy,
its topics, services and actions (`<actions execute|call="ALLOW">`, as sros2: an action's three
services and two topics under <action>/_action/) as DDS topic names (rt/, rq/...Request,
rr/...Reply), the graph topic
ros_discovery_info, everything else denied. Signatures are S/MIME detached, text mode, SHA-256.
"""

from __future__ import annotations

import argparse
import datetime
import os
import secrets
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

POLICY = Path(__file__).resolve().parent / "policy.xml"
ACTION_SERVICES = ("send_goal", "cancel_goal", "get_result")  # an action's services and topics, as rcl_action
ACTION_TOPICS = ("feedback", "status")  # names them: <action>/_action/<name>
GRAPH_TOPIC = "ros_discovery_info"  # rmw_dds_common's node-graph topic, a plain DDS name
SCHEMA = "http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_{}.xsd"
XSI = "http://www.w3.org/2001/XMLSchema-instance"


def dds_topics(profile: ET.Element) -> tuple[list[str], list[str]]:
    """(published, subscribed) DDS topic names of one policy profile, sorted, without repeats."""
    publish, subscribe = set(), set()
    for group in profile:
        names = [e.text.strip() for e in group]
        for name in names:
            if not name.startswith("/"):
                raise ValueError(f"policy names must be fully qualified, got '{name}'")
        if group.tag == "topics":
            if group.get("publish") == "ALLOW":
                publish.update("rt" + n for n in names)
            if group.get("subscribe") == "ALLOW":
                subscribe.update("rt" + n for n in names)
        elif group.tag == "services":
            if group.get("reply") == "ALLOW":  # serves: reads requests, writes replies
                subscribe.update(f"rq{n}Request" for n in names)
                publish.update(f"rr{n}Reply" for n in names)
            if group.get("request") == "ALLOW":  # calls: writes requests, reads replies
                publish.update(f"rq{n}Request" for n in names)
                subscribe.update(f"rr{n}Reply" for n in names)
        elif group.tag == "actions":  # as sros2: three services and two topics under <action>/_action/
            services = [f"{n}/_action/{s}" for n in names for s in ACTION_SERVICES]
            topics = [f"{n}/_action/{t}" for n in names for t in ACTION_TOPICS]
            if group.get("execute") == "ALLOW":  # serves the goals: reads requests, writes replies and topics
                subscribe.update(f"rq{n}Request" for n in services)
                publish.update(f"rr{n}Reply" for n in services)
                publish.update("rt" + n for n in topics)
            if group.get("call") == "ALLOW":  # sends goals: writes requests, reads replies and topics
                publish.update(f"rq{n}Request" for n in services)
                subscribe.update(f"rr{n}Reply" for n in services)
                subscribe.update("rt" + n for n in topics)
        else:
            raise ValueError(f"unsupported policy element <{group.tag}>")
    return sorted(publish), sorted(subscribe)


def _sub(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    element = ET.SubElement(parent, tag)
    element.text = text
    return element


def _domains(parent: ET.Element, domain_id: int) -> None:
    _sub(_sub(parent, "domains"), "id", str(domain_id))


def _document(kind: str) -> ET.Element:
    root = ET.Element("dds", {f"{{{XSI}}}noNamespaceSchemaLocation": SCHEMA.format(kind)})
    return root


def governance_xml(domain_id: int) -> bytes:
    root = _document("governance")
    rule = _sub(_sub(root, "domain_access_rules"), "domain_rule")
    _domains(rule, domain_id)
    for tag, value in (
        ("allow_unauthenticated_participants", "false"),
        ("enable_join_access_control", "true"),
        ("discovery_protection_kind", "ENCRYPT"),
        ("liveliness_protection_kind", "ENCRYPT"),
        ("rtps_protection_kind", "SIGN"),
    ):
        _sub(rule, tag, value)
    topic_rule = _sub(_sub(rule, "topic_access_rules"), "topic_rule")
    for tag, value in (
        ("topic_expression", "*"),
        ("enable_discovery_protection", "true"),
        ("enable_liveliness_protection", "true"),
        ("enable_read_access_control", "true"),
        ("enable_write_access_control", "true"),
        ("metadata_protection_kind", "ENCRYPT"),
        ("data_protection_kind", "ENCRYPT"),
    ):
        _sub(topic_rule, tag, value)
    return _serialise(root)


def permissions_xml(
    enclave: ET.Element, domain_id: int, not_before: datetime.datetime, not_after: datetime.datetime
) -> bytes:
    path = enclave.get("path")
    root = _document("permissions")
    grant = _sub(_sub(root, "permissions"), "grant")
    grant.set("name", path)
    _sub(grant, "subject_name", f"CN={path}")
    validity = _sub(grant, "validity")
    _sub(validity, "not_before", not_before.strftime("%Y-%m-%dT%H:%M:%S"))
    _sub(validity, "not_after", not_after.strftime("%Y-%m-%dT%H:%M:%S"))
    publish, subscribe = set(), set()
    for profile in enclave.iter("profile"):
        p, s = dds_topics(profile)
        publish.update(p)
        subscribe.update(s)
    for topics in ((sorted(publish), sorted(subscribe)), ([GRAPH_TOPIC], [GRAPH_TOPIC])):
        rule = _sub(grant, "allow_rule")
        _domains(rule, domain_id)
        for tag, names in zip(("publish", "subscribe"), topics):
            if names:
                listing = _sub(_sub(rule, tag), "topics")
                for name in names:
                    _sub(listing, "topic", name)
    _sub(grant, "default", "DENY")
    return _serialise(root)


def _serialise(root: ET.Element) -> bytes:
    ET.register_namespace("xsi", XSI)
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def openssl(*args: str) -> None:
    result = subprocess.run(["openssl", *args], capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"openssl {' '.join(args)} failed:\n{result.stderr}")


def _config(directory: Path, common_name: str, ca: bool) -> Path:
    """An openssl request/extension config, so nothing depends on the distribution's openssl.cnf."""
    extensions = "basicConstraints = critical, CA:TRUE, pathlen:1" if ca else "basicConstraints = CA:FALSE"
    config = directory / ("ca.cnf" if ca else "identity.cnf")
    config.write_text(f"[req]\nprompt = no\ndistinguished_name = dn\n[dn]\nCN = {common_name}\n[ext]\n{extensions}\n")
    return config


def new_key(path: Path) -> None:
    openssl("genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256", "-out", str(path))
    path.chmod(0o600)


def sign(document: Path, ca_cert: Path, ca_key: Path, signature: Path) -> None:
    """S/MIME detached signature (text mode, SHA-256) of `document`, as sros2 makes them."""
    openssl(
        "smime",
        "-sign",
        "-text",
        "-md",
        "sha256",
        "-in",
        str(document),
        "-out",
        str(signature),
        "-signer",
        str(ca_cert),
        "-inkey",
        str(ca_key),
    )


def link(target: Path, name: Path) -> None:
    name.symlink_to(os.path.relpath(target, name.parent))


def make_keystore(keystore: Path, policy: Path, domain_id: int, days: int) -> list[str]:
    """Write the keystore; returns the enclave paths."""
    if keystore.exists() and any(keystore.iterdir()):
        raise FileExistsError(f"{keystore} is not empty; remove it or choose another folder")
    public, private, enclaves_dir = keystore / "public", keystore / "private", keystore / "enclaves"
    for folder in (public, private, enclaves_dir):
        folder.mkdir(parents=True)
    private.chmod(0o700)
    now = datetime.datetime.now(datetime.UTC).replace(microsecond=0, tzinfo=None)
    not_before, not_after = now - datetime.timedelta(days=1), now + datetime.timedelta(days=days)
    ca_cert, ca_key = public / "ca.cert.pem", private / "ca.key.pem"

    with tempfile.TemporaryDirectory() as scratch_dir:
        scratch = Path(scratch_dir)
        new_key(ca_key)
        openssl(
            "req",
            "-x509",
            "-new",
            "-key",
            str(ca_key),
            "-config",
            str(_config(scratch, "tray_transport CA", True)),
            "-extensions",
            "ext",
            "-sha256",
            "-days",
            str(days),
            "-set_serial",
            "0x" + secrets.token_hex(16),
            "-out",
            str(ca_cert),
        )
        for role in ("identity_ca", "permissions_ca"):
            link(ca_cert, public / f"{role}.cert.pem")
            link(ca_key, private / f"{role}.key.pem")

        governance = enclaves_dir / "governance.xml"
        governance.write_bytes(governance_xml(domain_id))
        sign(governance, ca_cert, ca_key, enclaves_dir / "governance.p7s")

        paths = []
        for enclave in ET.parse(policy).getroot().iter("enclave"):
            path = enclave.get("path")
            if not path or not path.startswith("/"):
                raise ValueError(f"enclave path must start with '/', got '{path}'")
            folder = enclaves_dir / path.lstrip("/")
            folder.mkdir(parents=True)
            key, cert, request = folder / "key.pem", folder / "cert.pem", scratch / "identity.csr"
            new_key(key)
            config = _config(scratch, path, False)
            openssl("req", "-new", "-key", str(key), "-config", str(config), "-out", str(request))
            openssl(
                "x509",
                "-req",
                "-in",
                str(request),
                "-CA",
                str(ca_cert),
                "-CAkey",
                str(ca_key),
                "-set_serial",
                "0x" + secrets.token_hex(16),
                "-days",
                str(days),
                "-sha256",
                "-extfile",
                str(config),
                "-extensions",
                "ext",
                "-out",
                str(cert),
            )
            link(public / "identity_ca.cert.pem", folder / "identity_ca.cert.pem")
            link(public / "permissions_ca.cert.pem", folder / "permissions_ca.cert.pem")
            link(enclaves_dir / "governance.p7s", folder / "governance.p7s")
            permissions = folder / "permissions.xml"
            permissions.write_bytes(permissions_xml(enclave, domain_id, not_before, not_after))
            sign(permissions, ca_cert, ca_key, folder / "permissions.p7s")
            paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("keystore", type=Path, help="folder to create (must not exist or be empty)")
    parser.add_argument("--policy", type=Path, default=POLICY, help="SROS2 policy XML (default: security/policy.xml)")
    parser.add_argument(
        "--domain-id",
        type=int,
        default=int(os.environ.get("ROS_DOMAIN_ID", "0")),
        help="ROS domain the grants are for (default: $ROS_DOMAIN_ID or 0)",
    )
    parser.add_argument("--days", type=int, default=3650, help="validity of certificates and permissions, days")
    args = parser.parse_args(argv)
    try:
        paths = make_keystore(args.keystore, args.policy, args.domain_id, args.days)
    except (FileExistsError, ValueError, RuntimeError) as error:
        print(f"make_keystore: {error}", file=sys.stderr)
        return 1
    print(f"keystore {args.keystore} (domain {args.domain_id}): " + ", ".join(paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
