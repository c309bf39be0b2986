# shellcheck shell=bash
# Sourced by the scripts in this folder: prepares the environment the project runs in and
# builds the workspace. Idempotent: a later run only checks stamps (well under a second) and
# rebuilds what changed.
#
# Two paths:
# - pip-only (default, e.g. a fresh Debian 12 / Python 3.11 machine): a .venv with the pinned
#   ROS 2 Jazzy wheels, colcon and the project's dependencies (scripts/requirements.txt).
# - a full ROS 2 Jazzy install already sourced (ROS_DISTRO=jazzy and rclpy importable): the
#   scripts use it and do not install ROS again; a .venv-ros with --system-site-packages adds
#   only the non-ROS tools (rosbags, matplotlib, pytest, ...).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WS="$ROOT/ros2_ws"
PYTHON="${PYTHON:-python3}"

_log() { printf '[setup] %s\n' "$*" >&2; }

# The stamp is of the requirements' content alone: the same venv serves every checkout of them.
_sha() { cat "$@" | sha256sum | cut -c1-16; }

if [[ "${ROS_DISTRO:-}" == "jazzy" ]] && "$PYTHON" -c 'import rclpy' 2>/dev/null; then
    VENV="$ROOT/.venv-ros"
    REQS_KIND="system-ros"
else
    VENV="$ROOT/.venv"
    REQS_KIND="pip"
fi

_install_venv() {
    local stamp="$VENV/.requirements-stamp"
    local want
    want="$REQS_KIND-$(_sha "$ROOT/scripts/requirements.txt")"
    if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
        return 0
    fi
    if [[ "$REQS_KIND" == "pip" ]]; then
        _log "creating $VENV with the ROS 2 Jazzy wheels (first run, about a minute)"
        [[ -x "$VENV/bin/python" ]] || "$PYTHON" -m venv "$VENV"
        "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r "$ROOT/scripts/requirements.txt"
    else
        _log "using the sourced ROS 2 $ROS_DISTRO; creating $VENV for the non-ROS tools"
        [[ -x "$VENV/bin/python" ]] || "$PYTHON" -m venv --system-site-packages "$VENV"
        # Keep what the ROS install already provides (its numpy, scipy, yaml, matplotlib, pytest,
        # setuptools and colcon from the Ubuntu packages: ROS's compiled modules are built
        # against them); add only what is missing.
        "$VENV/bin/python" - "$ROOT/scripts/requirements.txt" <<'PY' \
            | "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r /dev/stdin
import importlib.util
import re
import sys
modules = {'pyyaml': 'yaml', 'ros-jazzy-rclpy[fastrtps]': 'rclpy',
           'ros-jazzy-common-interfaces': 'std_msgs', 'colcon-common-extensions': 'colcon',
           'mcap-ros2-support': 'mcap_ros2', 'pytest-timeout': 'pytest_timeout',
           'flake8-quotes': 'flake8_quotes', 'flake8-import-order': 'flake8_import_order',
           'flake8-docstrings': 'flake8_docstrings', 'flake8-builtins': 'flake8_builtins',
           'flake8-comprehensions': 'flake8_comprehensions'}
for line in open(sys.argv[1]):
    req = line.split('#')[0].strip()
    if not req:
        continue
    name = re.split('[=<>]', req)[0]
    module = modules.get(name, name.replace('-', '_'))
    if importlib.util.find_spec(module) is None:
        print(req)
PY
    fi
    echo "$want" > "$stamp"
}

_build_workspace() {
    local stamp="$WS/install/.build-stamp"
    local want
    # Rebuild when any tracked source under ros2_ws/src changed (content, not mtime).
    want="$(cd "$WS/src" && find . -type f -not -path '*/__pycache__/*' -not -name '*.pyc' \
        | LC_ALL=C sort | xargs sha256sum | sha256sum | cut -c1-16)"
    if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
        return 0
    fi
    _log "colcon build of ros2_ws"
    local colcon="colcon"
    [[ -x "$VENV/bin/colcon" ]] && colcon="$VENV/bin/colcon"
    (cd "$WS" && "$colcon" build --symlink-install --event-handlers console_cohesion- \
        summary- status- terminal_title- >"$WS/build.log" 2>&1) || {
        cat "$WS/build.log" >&2
        _log "colcon build failed (log above, also in ros2_ws/build.log)"
        return 1
    }
    echo "$want" > "$stamp"
}

_install_venv
# shellcheck disable=SC1091
source "$VENV/bin/activate"
if [[ "$REQS_KIND" == "pip" ]]; then
    # The venv is itself an ament prefix (message packages, rclpy) but nothing exports it.
    export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
_build_workspace
# colcon's setup scripts reference unset variables; source them outside `set -u`.
set +u
# shellcheck disable=SC1091
source "$WS/install/setup.bash"
set -u
export PROJECT_ROOT="$ROOT"
