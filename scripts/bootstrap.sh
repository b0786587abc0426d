#!/usr/bin/env bash
# Set up tv on a fresh machine (Python 3.11-3.13, no ROS installed): create .venv, install the
# pinned dependencies (requirements.txt + constraints.txt), rewrite the ROS wheels' CMake export
# paths and build ros2_ws with colcon. Idempotent: steps whose inputs did not change are skipped.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
t0=$SECONDS
log() { echo "[bootstrap +$((SECONDS - t0))s] $*"; }

python=${TV_PYTHON:-python3}
if [[ ! -x .venv/bin/python ]]; then
  "$python" -c 'import sys; assert (3, 11) <= sys.version_info[:2] <= (3, 13), sys.version' \
    || { echo "bootstrap: need Python 3.11-3.13 (set TV_PYTHON)" >&2; exit 1; }
  log "creating .venv with $("$python" --version)"
  "$python" -m venv .venv
fi
py=$root/.venv/bin/python

deps_hash=$(cat requirements.txt constraints.txt scripts/fix_ros_cmake.py | sha256sum | cut -d' ' -f1)
if [[ "$(cat .venv/.tv-deps 2>/dev/null)" != "$deps_hash" ]]; then
  log "installing pinned dependencies (first run: several minutes)"
  # (this machine's pip configuration warns about absent local index folders: filtered out)
  set +e
  { "$py" -m pip install -q --upgrade "pip==26.3" \
      && "$py" -m pip install -q -r requirements.txt -c constraints.txt; } 2>&1 \
    | grep -v "^WARNING: Location '.*' is ignored"
  rc=${PIPESTATUS[0]}
  set -e
  [[ $rc == 0 ]] || { echo "bootstrap: pip install failed (exit $rc)" >&2; exit 1; }
  "$py" scripts/fix_ros_cmake.py
  echo "$deps_hash" > .venv/.tv-deps
else
  log "dependencies up to date"
fi

# colcon build: skipped when nothing that the build reads has changed (python sources are
# symlink-installed, so editing them needs no rebuild).
build_hash=$( (echo "$deps_hash"; find ros2_ws/src -type f \( -name package.xml -o -name setup.py \
  -o -name setup.cfg -o -name CMakeLists.txt -o -name '*.msg' -o -path '*/resource/*' \
  -o -path '*/config/*' \) -print0 | sort -z | xargs -0 sha256sum) | sha256sum | cut -d' ' -f1)
if [[ "$(cat ros2_ws/install/.tv-build 2>/dev/null)" != "$build_hash" ]]; then
  log "building ros2_ws with colcon"
  (
    cd ros2_ws
    # shellcheck disable=SC1091
    source "$root/.venv/bin/activate"
    export CMAKE_PREFIX_PATH="$root/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
    export AMENT_PREFIX_PATH="$root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
    colcon --log-base log build --symlink-install --event-handlers console_cohesion- \
      --cmake-args -DPython3_EXECUTABLE="$py" -DBUILD_TESTING=OFF >"$root/ros2_ws/build.log" 2>&1 \
      || { tail -40 "$root/ros2_ws/build.log" >&2; echo "bootstrap: colcon build failed (ros2_ws/build.log)" >&2; exit 1; }
  )
  echo "$build_hash" > ros2_ws/install/.tv-build
else
  log "ros2_ws build up to date"
fi
log "done: now 'source scripts/env.sh'"
