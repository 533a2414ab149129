#!/usr/bin/env bash
# Takes a fresh Debian 12 / Python 3.11 machine to a working tray_transport install:
#   1. Debian packages (PortAudio for sounddevice, CMake and a compiler for msg_defs/,
#      xmllint, openssl and ip for the security and network-isolation tests, Chromium for the
#      view's browser test),
#   2. .venv with every Python dependency from requirements.txt (ROS 2 Jazzy from wheels),
#   3. the interface packages of msg_defs/ built and installed into .venv: tray_transport_interfaces,
#      and control_msgs and tf2_msgs, which the registry lacks (unless a real one is there),
#   4. this package installed editable into .venv, its executables in .venv/lib/tray_transport
#      (where `ros2 run` and launch files look) and linked from .venv/bin (where a venv's user does).
# Idempotent: each step records a hash of its inputs and is skipped when they are unchanged.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${TRAY_TRANSPORT_VENV:-$repo/.venv}"
python="${PYTHON:-python3}"
stamps="$venv/.tray_transport_stamps"

say() { printf '[setup] %s\n' "$*"; }
inputs_hash() { (cd "$repo" && cat "$@" | sha256sum | cut -d' ' -f1); }
up_to_date() { [ -f "$stamps/$1" ] && [ "$(cat "$stamps/$1")" = "$2" ]; }
mark_done() { mkdir -p "$stamps"; echo "$2" > "$stamps/$1"; }

# 1. Debian packages ------------------------------------------------------------------
# chromium: the browser test of `tray-transport view` (test/system/test_view_browser.py), headless
apt_packages=(libportaudio2 cmake g++ make pulseaudio pulseaudio-utils libasound2-plugins libxml2-utils openssl iproute2 chromium)
missing=()
for p in "${apt_packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  say "installing Debian packages: ${missing[*]}"
  sudo_cmd=(); [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# 2. Python environment -----------------------------------------------------------------
if [ ! -x "$venv/bin/python" ]; then
  say "creating $venv"
  "$python" -m venv "$venv"
fi
req_hash=$(inputs_hash requirements.txt)
if ! up_to_date requirements "$req_hash"; then
  say "installing requirements.txt into $venv"
  "$venv/bin/python" -m pip install -q -r "$repo/requirements.txt"
  mark_done requirements "$req_hash"
fi

# 3. Interface packages from msg_defs/ ---------------------------------------------------
# tray_transport_interfaces, and stand-ins for two packages that a native install has and the
# registry does not: control_msgs (FollowJointTrajectory) and tf2_msgs (TFMessage), field for
# field as upstream (test/test_interface_hashes.py checks their type hashes). A stand-in's
# folder holds COLCON_IGNORE, so colcon never builds it over the real package, and here it is
# skipped where the venv has a real package of its name (a registry wheel, should one appear).
# The packages depend on the wheels' packages only, not on one another, so they are configured
# and built side by side. One stamp covers all of msg_defs/: a change rebuilds every package.
interface_packages=(tray_transport_interfaces control_msgs tf2_msgs)
real_package_in_venv() {  # whether the venv has a package $1 that is not a stand-in from msg_defs/
  [ -e "$venv/share/ament_index/resource_index/packages/$1" ] \
    && ! grep -q '<tray_transport_stand_in/>' "$venv/share/$1/package.xml" 2>/dev/null
}
build_interface_package() {  # $1: package folder under msg_defs/; logs in build/$1
  local build="$repo/build/$1"
  rm -rf "$build" && mkdir -p "$build" && cd "$build" || return 1
  export CMAKE_PREFIX_PATH="$venv" AMENT_PREFIX_PATH="$venv" PATH="$venv/bin:$PATH"
  cmake "$repo/msg_defs/$1" -DCMAKE_INSTALL_PREFIX="$venv" -DPython3_EXECUTABLE="$venv/bin/python" \
    -DBUILD_TESTING=OFF > cmake.log 2>&1 || { cat cmake.log; return 1; }
  make -j"$(nproc)" > make.log 2>&1 || { tail -50 make.log; return 1; }
  make install > install.log 2>&1 || { tail -50 install.log; return 1; }
}
msg_hash=$(inputs_hash $(cd "$repo" && find msg_defs -type f | sort) requirements.txt)
if ! up_to_date interfaces "$msg_hash"; then
  rm -f "$stamps/interfaces"  # a build that fails half-way through its install is redone next time
  declare -A interface_builds=()
  for package in "${interface_packages[@]}"; do
    if [ -f "$repo/msg_defs/$package/COLCON_IGNORE" ] && real_package_in_venv "$package"; then
      say "using the $package installed in $venv (not building the stand-in msg_defs/$package)"
      continue
    fi
    say "building $package from msg_defs/$package into $venv"
    build_interface_package "$package" &
    interface_builds[$package]=$!
  done
  failed=()
  for package in "${!interface_builds[@]}"; do
    wait "${interface_builds[$package]}" || failed+=("$package")
  done
  [ ${#failed[@]} -eq 0 ] || { say "building ${failed[*]} failed (logs in $repo/build/<package>/)"; exit 1; }
  mark_done interfaces "$msg_hash"
fi

# 4. This package, editable -------------------------------------------------------------
pkg_hash=$(inputs_hash setup.py setup.cfg package.xml)
if ! up_to_date package "$pkg_hash"; then
  say "installing tray_transport (editable) into $venv"
  "$venv/bin/python" -m pip install -q --no-deps --no-build-isolation -e "$repo"
  mark_done package "$pkg_hash"
fi
# setup.cfg puts the console scripts into lib/tray_transport, a ROS package's place for its
# executables; .venv/bin (on PATH once the venv is activated) gets a relative link to each.
# Checked on every run, so a venv made before this step gets them too.
for executable in "$venv/lib/tray_transport"/*; do
  [ -f "$executable" ] && [ -x "$executable" ] || continue
  link="$venv/bin/${executable##*/}" target="../lib/tray_transport/${executable##*/}"
  [ "$(readlink "$link" 2>/dev/null)" = "$target" ] || ln -sfn "$target" "$link"
done
[ -x "$venv/bin/tray-transport" ] || { say "no executable $venv/bin/tray-transport"; exit 1; }

"$venv/bin/python" -c "import rclpy, pinocchio, proxsuite, tray_transport, tray_transport_interfaces.srv
import tray_transport_interfaces.action, control_msgs.action, tf2_msgs.msg" \
  || { say "import check failed"; exit 1; }
say "ready: source $venv/bin/activate"
