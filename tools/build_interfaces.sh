#!/usr/bin/env bash
# Build interfaces/control_msgs (control_msgs 5.8.0 trimmed to FollowJointTrajectory; not on
# PyPI) into a venv, so that `from control_msgs.action import FollowJointTrajectory` works there
# without a ROS install or any environment at run time.
#
#   bash tools/build_interfaces.sh VENV           build unless cached
#   bash tools/build_interfaces.sh --check VENV   exit 0 if cached, 1 if a build is due
#
# Cached: nothing is done when VENV already has control_msgs built from the same sources (a
# sha256 of the interface files, requirements-build.txt and this script). Fails soft: on any
# error it prints one line and exits 0, and does not try again for the same sources until
# VENV/.build/control_msgs.failed is deleted; the ~/joint_trajectory topic works without
# control_msgs, only the ~/follow_joint_trajectory action is then missing. On a ROS install the
# distribution's control_msgs (rosdep key control_msgs) is used and this script is not needed.
#
# The ~2 min of a build (on 2 cores): pip install of requirements-build.txt (a few s), the
# rosidl generators and the C/C++ type supports of 3 interfaces; nothing is needed at run time
# but the venv (the libraries get an RPATH to VENV/lib).
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
check=0
if [ "${1:-}" = --check ]; then check=1; shift; fi
venv="$(cd "${1:?usage: build_interfaces.sh [--check] VENV}" && pwd)"
src="$here/interfaces/control_msgs"
py="$venv/bin/python"
stamp="$venv/share/control_msgs/.adaptive_control_source.sha256"
log() { printf '[build_interfaces] %s\n' "$*" >&2; }

work="$venv/.build/control_msgs"
blog="$venv/.build/control_msgs.log"
failed="$venv/.build/control_msgs.failed"
sum=""
fail() {
  log "control_msgs not built ($1; see $blog): the ~/joint_trajectory topic works," \
      "the ~/follow_joint_trajectory action is not available"
  [ -n "$sum" ] && { mkdir -p "$work"; printf '%s\n%s\n' "$sum" "$1" > "$failed"; }
  exit 0
}

sum=$(cd "$here" && cat tools/build_interfaces.sh requirements-build.txt \
        $(find interfaces/control_msgs -type f | LC_ALL=C sort) | sha256sum | cut -d' ' -f1)
site=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])' 2>/dev/null) \
  || { [ "$check" = 1 ] && exit 1; mkdir -p "$work"; fail "no Python at $py"; }
if [ "$(cat "$stamp" 2>/dev/null)" = "$sum" ] && [ -d "$site/control_msgs/action" ]; then
  exit 0
fi
[ "$check" = 1 ] && exit 1
# a build that failed from these same sources is not tried again at every call
if [ "$(head -n1 "$failed" 2>/dev/null)" = "$sum" ]; then
  sum=""
  fail "$(sed -n 2p "$failed"), at an earlier call; delete $failed to try again"
fi

mkdir -p "$work"
: > "$blog"
command -v cmake >/dev/null || fail "no cmake"
command -v c++ >/dev/null || command -v g++ >/dev/null || fail "no C++ compiler"
start=$(date +%s)
log "building control_msgs 5.8.0 (FollowJointTrajectory) into $venv (about 2 minutes, once)"
"$py" -m pip install -q --disable-pip-version-check -r "$here/requirements-build.txt" \
  -c "$here/constraints.txt" >>"$blog" 2>&1 || fail "pip install of requirements-build.txt failed"

# The wheels' CMake exports name the include directories of the container they were built in
# (/opt/python/cpXY-cpXY/...): point them at this venv's Python and numpy headers.
py_inc=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
np_inc=$("$py" -c 'import numpy; print(numpy.get_include())') || fail "numpy missing"
grep -rlE '/opt/python/cp[0-9]+-cp[0-9]+' "$venv/share" --include='*.cmake' 2>/dev/null \
  | while read -r f; do
      sed -i -E \
        -e "s#/opt/python/cp[0-9]+-cp[0-9]+/lib/python[0-9.]+/site-packages/numpy/_core/include#$np_inc#g" \
        -e "s#/opt/python/cp[0-9]+-cp[0-9]+/include/python[0-9.]+#$py_inc#g" "$f"
    done

export PATH="$venv/bin:$PATH"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$venv"
rm -rf "$work/build"
cmake -S "$src" -B "$work/build" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
  -DCMAKE_INSTALL_PREFIX="$venv" -DCMAKE_PREFIX_PATH="$venv" \
  -DCMAKE_INSTALL_RPATH="$venv/lib" -DPython3_EXECUTABLE="$py" -DPYTHON_EXECUTABLE="$py" \
  >>"$blog" 2>&1 || fail "cmake configure failed"
cmake --build "$work/build" -j "$(nproc 2>/dev/null || echo 2)" >>"$blog" 2>&1 \
  || fail "cmake build failed"
cmake --install "$work/build" >>"$blog" 2>&1 || fail "cmake install failed"
AMENT_PREFIX_PATH="$venv" "$py" -c 'from control_msgs.action import FollowJointTrajectory' \
  >>"$blog" 2>&1 || fail "the built control_msgs does not import"
echo "$sum" > "$stamp"
rm -f "$failed"
rm -rf "$work/build"
log "control_msgs built in $(( $(date +%s) - start )) s"
exit 0
