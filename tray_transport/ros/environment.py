"""DDS settings for every process tray_transport starts: loopback only, a domain of its own.

By default Fast DDS announces itself by multicast on every interface. Tests, benchmarks and
the demo call `isolated_ros_environment()` before rclpy starts: discovery stays on this host
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), Fast DDS's transports are bound to loopback and
shared memory (FASTRTPS_DEFAULT_PROFILES_FILE=config/fastdds_loopback_only.xml: LOCALHOST
alone stops announcements but still answers a host that names this one in its
ROS_STATIC_PEERS), and the process group gets a ROS_DOMAIN_ID that no other concurrent group
holds (an exclusive lock file per domain id). Child processes inherit all of it through the
environment. Multi-host use is an explicit opt-in: set ROS_AUTOMATIC_DISCOVERY_RANGE (or
ROS_STATIC_PEERS) yourself and pass `respect_user_settings=True` (docs/security.md).
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

from tray_transport.resources import CONFIG_DIR

LOOPBACK_PROFILE = CONFIG_DIR / "fastdds_loopback_only.xml"
_LOCK_DIR = Path(tempfile.gettempdir()) / "tray_transport_ros_domains"
_held_lock = None  # keeps the domain's lock file open for the life of the process
# Domain ids 0..101 are safe on Linux with the default port mapping; 0 is left to users.
_DOMAIN_RANGE = range(1, 102)


def _claim_domain() -> int:
    global _held_lock
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = os.getpid() % len(_DOMAIN_RANGE)
    ids = list(_DOMAIN_RANGE)
    for domain in ids[start:] + ids[:start]:
        handle = open(_LOCK_DIR / f"{domain}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held_lock = handle
        return domain
    raise RuntimeError(f"every ROS domain id in {_DOMAIN_RANGE} is held by another tray_transport process")


def isolated_ros_environment(respect_user_settings: bool = False) -> dict[str, str]:
    """Pin DDS discovery to loopback and claim a free ROS_DOMAIN_ID for this process group.

    Sets the variables in os.environ (so child processes inherit them) and returns them.
    A domain already claimed by this process is kept.
    """
    _discovery_settings(respect_user_settings)
    if _held_lock is None and not (respect_user_settings and "ROS_DOMAIN_ID" in os.environ):
        os.environ["ROS_DOMAIN_ID"] = str(_claim_domain())
    return _settings()


def joined_ros_environment(respect_user_settings: bool = False) -> dict[str, str]:
    """Loopback DDS as `isolated_ros_environment`, on the domain already in ROS_DOMAIN_ID (ROS's 0 if
    unset): for a process that joins a running cell (the view; the demo logs its domain) instead of
    claiming one of its own."""
    _discovery_settings(respect_user_settings)
    return _settings()


def _discovery_settings(respect_user_settings: bool) -> None:
    if not respect_user_settings:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ.pop("ROS_STATIC_PEERS", None)
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(LOOPBACK_PROFILE)
    else:
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")


def _settings() -> dict[str, str]:
    return {
        key: os.environ[key]
        for key in (
            "ROS_AUTOMATIC_DISCOVERY_RANGE",
            "ROS_DOMAIN_ID",
            "RMW_IMPLEMENTATION",
            "FASTRTPS_DEFAULT_PROFILES_FILE",
        )
        if key in os.environ
    }
