#!/usr/bin/env bash
# Sets up the machine (scripts/setup.sh) and runs the test suite on loopback DDS.
# Extra arguments go to pytest, e.g. scripts/test.sh -k friction
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/scripts/setup.sh"
# test/conftest.py also pins these and claims a free ROS_DOMAIN_ID per test process.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
cd "$repo"
exec "${TRAY_TRANSPORT_VENV:-$repo/.venv}/bin/python" -m pytest -q "$@"
