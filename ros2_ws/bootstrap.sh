#!/usr/bin/env bash
# Bootstrap of the hp-twin workspace: everything a fresh machine needs, nothing else.
#
#   1. python  check that a CPython 3.11 with venv and headers is there (and, to build,
#              cmake, make and a C/C++ compiler)
#   2. venv    create ros2_ws/.venv and pip-install ros2_ws/requirements.txt (pinned)
#   3. fixup   rewrite the wheels' build-machine paths in <venv>/share/*/cmake/*.cmake
#   4. build   colcon build --symlink-install of ros2_ws/src (hp_msgs, hp_sim, hp_optimizer,
#              hp_bag, hp_ident, hp_ros, hp_live, hp_bringup); the hp-* command-line tools linked into ros2_ws/bin
#   5. npm     npm ci in tests/js: Foxglove's libraries, pinned by tests/js/package-lock.json,
#              for the tests that open bags the way Foxglove does (needs Node.js >= 20, npm)
#   5b. apt    Debian's chromium (headless) for the page's browser test, when missing and run as root
#   6. env     write ros2_ws/env.sh (source it to get the venv + ROS 2 environment)
#   7. jit     compile hp_sim's numba kernels into their cache (hp_sim/hp_sim/__pycache__), so
#              that no later process, the first main job included, compiles them
#
# Idempotent: steps 2, 4, 5 and 7 are skipped when the stamp of their inputs is unchanged, so a
# re-run with nothing changed takes seconds. Logs: ros2_ws/log/bootstrap/. A failing step
# stops the bootstrap with its name, its log and what to do, and a non-zero exit.
#
# Usage: ros2_ws/bootstrap.sh [--force] [--clean] [--quiet]
#   --force  re-run pip, the build, npm and the JIT compile even if the stamps say they are current
#   --clean  delete .venv, build/, install/, tests/js/node_modules and the stamps first
#            (a from-scratch bootstrap)
#   --quiet  print nothing when everything is already current
# Environment: HP_TWIN_PYTHON  interpreter for the venv (default: python3 on PATH; must be 3.11)
set -euo pipefail

WS="$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")" && pwd)"
REPO="$(cd "$WS/.." && pwd)"
VENV="$WS/.venv"
REQUIREMENTS="$WS/requirements.txt"
LOG_DIR="$WS/log/bootstrap"
PIP_STAMP="$WS/.bootstrap-stamp-pip"
BUILD_STAMP="$WS/.bootstrap-stamp-build"
NPM_STAMP="$WS/.bootstrap-stamp-npm"
JIT_STAMP="$WS/.bootstrap-stamp-jit"
JS_DIR="$REPO/tests/js"
LOCK_FILE="$WS/.bootstrap-stamp.lock"
ENV_SCRIPT="$WS/env.sh"
BASE_PYTHON="${HP_TWIN_PYTHON:-python3}"
# Paths of the wheels' own build machine that leak into their CMake export files.
LEAKED_PY_INCLUDE="/opt/python/cp311-cp311/include/python3.11"
LEAKED_NUMPY_INCLUDE="/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"

FORCE=0
CLEAN=0
QUIET=0
for arg in "$@"; do
    case "$arg" in
        --force) FORCE=1 ;;
        --clean) CLEAN=1 ;;
        --quiet) QUIET=1 ;;
        -h|--help) sed -n '2,/^set -euo/p' "${BASH_SOURCE[0]}" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "bootstrap: unknown option '$arg' (see --help)" >&2; exit 2 ;;
    esac
done

say() { echo "bootstrap: $*"; }

# fail STEP LOG HINT: report a failed step and stop.
fail() {
    local step="$1" log="$2" hint="$3"
    {
        echo
        echo "bootstrap: step '$step' FAILED."
        if [[ -n "$log" && -f "$log" ]]; then
            echo "bootstrap: last lines of its log ($log):"
            # (pip's notes about this machine's optional local package mirrors are noise here)
            grep -v "is ignored: it is neither a file nor a directory" "$log" | tail -n 25 | sed 's/^/    | /'
            echo "bootstrap: full log: $log"
        fi
        echo "bootstrap: what to do: $hint"
    } >&2
    exit 1
}

# run_logged STEP LOG HINT CMD...: run CMD with its output in LOG; fail loudly if it fails.
run_logged() {
    local step="$1" log="$2" hint="$3"
    shift 3
    if ! "$@" >"$log" 2>&1; then
        fail "$step" "$log" "$hint"
    fi
}

# Hash of the given files (names and contents), stable across machines.
hash_files() {
    local f
    for f in "$@"; do
        printf '%s\n' "${f#"$REPO"/}"
        if [[ -L "$f" ]]; then readlink "$f"; elif [[ -d "$f" ]]; then echo "(directory)"; else cat "$f"; fi
    done | sha256sum | cut -d' ' -f1
}

stamp_current() { # stamp_current FILE KEY
    [[ "$FORCE" == 0 && -f "$1" && "$(cat "$1")" == "$2" ]]
}

# Hash of this script as the pip and build stamps see it: without its npm and jit steps
# (between the '# >>> npm step' and '# <<< npm step' lines, and likewise for jit), whose
# edits need no new venv or build.
bootstrap_key() {
    sed -e '/^# >>> npm step/,/^# <<< npm step/d' -e '/^# >>> jit step/,/^# <<< jit step/d' "$WS/bootstrap.sh" \
        | sha256sum | cut -d' ' -f1
}

mkdir -p "$LOG_DIR"
# One bootstrap at a time per workspace (several shells may call hp-twin at once).
exec 9>"$LOCK_FILE"
if ! flock -w 1800 9; then
    fail "lock" "" "another bootstrap has held $LOCK_FILE for 30 min; check for a stuck process."
fi

if [[ "$CLEAN" == 1 ]]; then
    say "--clean: removing .venv, build, install, tests/js/node_modules and stamps"
    rm -rf "$VENV" "$WS/build" "$WS/install" "$JS_DIR/node_modules" "$PIP_STAMP" "$BUILD_STAMP" "$NPM_STAMP" "$JIT_STAMP" "$ENV_SCRIPT"
fi

t_start=$SECONDS
did_work=0

# ---------------------------------------------------------------- 1. python
# (whether the venv's interpreter starts: -S, without the site packages' .pth hooks, takes
# a tenth of the time, and every hp-twin command passes here)
venv_ok() { [[ -x "$VENV/bin/python" ]] && "$VENV/bin/python" -S -c '' >/dev/null 2>&1; }
if ! venv_ok; then
    if ! command -v "$BASE_PYTHON" >/dev/null 2>&1; then
        fail "python" "" "no '$BASE_PYTHON' on PATH. Install CPython 3.11 (Debian: apt-get install python3 python3-venv python3-dev) or set HP_TWIN_PYTHON=/path/to/python3.11."
    fi
    py_check_log="$LOG_DIR/python.log"
    run_logged "python" "$py_check_log" \
        "the venv needs CPython 3.11 with the venv module and its C headers (Debian: apt-get install python3.11-venv python3.11-dev), or set HP_TWIN_PYTHON to one." \
        "$BASE_PYTHON" -c '
import os, sys, sysconfig, venv
print(sys.executable, sys.version)
assert sys.version_info[:2] == (3, 11), "need Python 3.11 (the ROS 2 wheels are cp311), found %d.%d" % sys.version_info[:2]
inc = sysconfig.get_paths()["include"]
assert os.path.isfile(os.path.join(inc, "Python.h")), "no Python.h in " + inc
'
fi

# ---------------------------------------------------------------- 2. venv + pip
pip_key="$(hash_files "$REQUIREMENTS")-$(bootstrap_key)"
if venv_ok && stamp_current "$PIP_STAMP" "$pip_key"; then
    :
else
    did_work=1
    t0=$SECONDS
    if ! venv_ok; then
        say "[venv] creating $VENV with $("$BASE_PYTHON" -c 'import sys; print(sys.executable)')"
        rm -rf "$VENV"
        run_logged "venv" "$LOG_DIR/venv.log" \
            "could not create the venv; check disk space (df -h $WS) and that '$BASE_PYTHON -m venv' works." \
            "$BASE_PYTHON" -m venv "$VENV"
    fi
    say "[pip] installing ros2_ws/requirements.txt (into a new venv: 1-2 min; log: $LOG_DIR/pip.log)"
    rm -f "$PIP_STAMP" "$BUILD_STAMP"
    run_logged "pip install" "$LOG_DIR/pip.log" \
        "read the log: a version pinned in $REQUIREMENTS may be missing from the package index, or the network/disk failed. Fix the pin (pip index versions NAME) and re-run $WS/bootstrap.sh." \
        "$VENV/bin/python" -m pip install --no-input --disable-pip-version-check -r "$REQUIREMENTS"
    run_logged "pip check" "$LOG_DIR/pip-check.log" \
        "the pinned set has conflicting requirements; adjust $REQUIREMENTS so that 'pip check' passes." \
        "$VENV/bin/python" -m pip check
    echo "$pip_key" >"$PIP_STAMP"
    say "[pip] done in $((SECONDS - t0)) s"
fi

# ---------------------------------------------------------------- 3. CMake export fix-up
# Cheap, so it always runs: a no-op once the files are rewritten.
mapfile -t leaky < <(grep -rlF "/opt/python/cp311-cp311" "$VENV"/share/*/cmake/ 2>/dev/null || true)
if (( ${#leaky[@]} > 0 )); then
    did_work=1
    fix_log="$LOG_DIR/fixup.log"
    real_py_include="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])' 2>"$fix_log")" \
        || fail "cmake fix-up" "$fix_log" "the venv python does not run; re-run with --clean."
    real_numpy_include="$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())' 2>>"$fix_log")" \
        || fail "cmake fix-up" "$fix_log" "numpy does not import in the venv; re-run with --force (or --clean)."
    say "[fixup] rewriting build-machine paths in ${#leaky[@]} CMake export files"
    sed -i -e "s|$LEAKED_NUMPY_INCLUDE|$real_numpy_include|g" \
        -e "s|$LEAKED_PY_INCLUDE|$real_py_include|g" "${leaky[@]}"
    if grep -rlF "/opt/python/cp311-cp311" "$VENV"/share/*/cmake/ >"$fix_log" 2>&1; then
        fail "cmake fix-up" "$fix_log" "these CMake files still name /opt/python/cp311-cp311 paths this bootstrap does not know; add them to the fix-up in $WS/bootstrap.sh."
    fi
fi

# ---------------------------------------------------------------- 4. colcon build
# The ament_python packages (paths from the repository root), in dependency order.
PYTHON_PACKAGES=(hp_sim hp_optimizer ros2_ws/src/hp_bag ros2_ws/src/hp_ident ros2_ws/src/hp_ros ros2_ws/src/hp_live ros2_ws/src/hp_bringup)
build_inputs=()
mapfile -t build_inputs < <(
    cd "$REPO" && {
        find hp_msgs -type f ! -path '*/__pycache__/*'
        for pkg in "${PYTHON_PACKAGES[@]}"; do
            name="$(basename "$pkg")"
            printf '%s\n' "$pkg/package.xml" "$pkg/setup.py" "$pkg/setup.cfg" "$pkg/resource/$name"
        done
        find ros2_ws/src -maxdepth 1 -mindepth 1
    } | LC_ALL=C sort | sed "s|^|$REPO/|"
)
# The python packages are symlink-installed, so their files' contents need no rebuild, but
# a file added or removed (a data file that setup.py installs, say) does: hash their names.
python_tree="$(cd "$REPO" && find "${PYTHON_PACKAGES[@]}" \( -name __pycache__ -o -name '*.egg-info' \) -prune \
    -o -type f ! -name '*.pyc' -print | LC_ALL=C sort | sha256sum | cut -d' ' -f1)"
build_key="$(hash_files "${build_inputs[@]}" "$PIP_STAMP")-$(bootstrap_key)-$python_tree"
if [[ -f "$WS/install/setup.bash" ]] && stamp_current "$BUILD_STAMP" "$build_key"; then
    :
else
    did_work=1
    t0=$SECONDS
    for tool in cmake make cc c++; do
        command -v "$tool" >/dev/null 2>&1 \
            || fail "build tools" "" "'$tool' is not on PATH; the interface build needs CMake >= 3.16, make and a C/C++ compiler (Debian: apt-get install cmake build-essential)."
    done
    say "[build] colcon build --symlink-install (log: $LOG_DIR/colcon.log)"
    rm -f "$BUILD_STAMP"
    build_env=(
        env
        "PATH=$VENV/bin:$PATH"
        "VIRTUAL_ENV=$VENV"
        "AMENT_PREFIX_PATH=$VENV"
        "CMAKE_PREFIX_PATH=$VENV"
        "PYTHONNOUSERSITE=1"
    )
    run_logged "colcon build" "$LOG_DIR/colcon.log" \
        "read the log (per-package logs: $WS/log/latest_build/<pkg>/). A .msg/.srv/.action syntax error or a bad package.xml is reported there; fix it and re-run $WS/bootstrap.sh. If CMake cannot find a package, a build wheel may be missing from $REQUIREMENTS." \
        "${build_env[@]}" bash -c 'cd "$1" && shift && exec "$@"' _ "$WS" \
        "$VENV/bin/colcon" --log-base "$WS/log" build \
        --base-paths "$WS/src" --build-base "$WS/build" --install-base "$WS/install" \
        --symlink-install --event-handlers console_direct- console_cohesion+ \
        --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF
    echo "$build_key" >"$BUILD_STAMP"
    say "[build] done in $((SECONDS - t0)) s"
fi

# ---------------------------------------------------------------- 4b. command links
# The workspace's command-line tools (hp-record, hp-score, ...) on PATH: links in ros2_ws/bin
# (the node executables stay in install/<pkg>/lib/<pkg>, where `ros2 run` finds them).
mkdir -p "$WS/bin"
links_now="$(cd "$WS" && find install -path 'install/*/lib/*/hp-*' ! -path '*/site-packages/*' 2>/dev/null | LC_ALL=C sort)"
links_had="$(find "$WS/bin" -maxdepth 1 -type l -name 'hp-*' -exec readlink {} \; | sed "s|^$WS/||" | LC_ALL=C sort)"
if [[ "$links_now" != "$links_had" ]]; then
    rm -f "$WS"/bin/hp-*
    while IFS= read -r f; do
        [[ -n "$f" ]] && ln -s "$WS/$f" "$WS/bin/$(basename "$f")"
    done <<<"$links_now"
fi

# >>> npm step
# ---------------------------------------------------------------- 5. npm (tests/js)
# Foxglove's TypeScript libraries for the tests, exactly as package-lock.json pins them.
# --prefer-offline: the npm cache is enough once it holds them (no network needed then).
npm_key="$(hash_files "$JS_DIR/package-lock.json")"
if [[ -f "$JS_DIR/node_modules/.package-lock.json" ]] && stamp_current "$NPM_STAMP" "$npm_key"; then
    :
else
    did_work=1
    t0=$SECONDS
    npm_hint="the test suite decodes bags with Foxglove's libraries under Node.js: install Node.js >= 20 with npm (Debian/Ubuntu: apt-get install nodejs npm, or https://nodejs.org), then re-run $WS/bootstrap.sh."
    for tool in node npm; do
        command -v "$tool" >/dev/null 2>&1 || fail "npm" "" "'$tool' is not on PATH; $npm_hint"
    done
    node -e 'process.exit(Number(process.versions.node.split(".")[0]) >= 20 ? 0 : 1)' \
        || fail "npm" "" "node $(node --version) is too old; $npm_hint"
    say "[npm] npm ci in tests/js (log: $LOG_DIR/npm.log)"
    rm -f "$NPM_STAMP"
    run_logged "npm ci" "$LOG_DIR/npm.log" \
        "read the log: npm needs the registry (network, or ~/.npmrc settings) unless its cache (~/.npm) already holds every package of $JS_DIR/package-lock.json; if package.json and the lock disagree, regenerate the lock with 'npm install' there." \
        bash -c 'cd "$1" && exec npm ci --prefer-offline --no-audit --no-fund' _ "$JS_DIR"
    echo "$npm_key" >"$NPM_STAMP"
    say "[npm] done in $((SECONDS - t0)) s"
fi
# <<< npm step

# ---------------------------------------------------------------- 5b. chromium (apt)
# Headless Chromium for the strut-health page's browser test (tests/process/test_live_page.py):
# Debian's package, installed when missing and this runs as root with apt-get; otherwise that
# test skips and says why. Not fatal: nothing else needs it.
if ! command -v chromium >/dev/null 2>&1; then
    if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
        did_work=1
        say "[apt] installing chromium (log: $LOG_DIR/apt-chromium.log)"
        if (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium) \
            >"$LOG_DIR/apt-chromium.log" 2>&1; then
            say "[apt] chromium installed"
        else
            say "[apt] could not install chromium (see $LOG_DIR/apt-chromium.log): the browser test will skip"
        fi
    fi
fi

# ---------------------------------------------------------------- 6. env.sh
env_tmp="$(mktemp "$WS/.env.sh.XXXXXX")"
cat >"$env_tmp" <<EOF
# Generated by ros2_ws/bootstrap.sh; do not edit (re-run the bootstrap instead).
# Source it from bash:  . ros2_ws/env.sh   -> the venv, the ROS 2 wheels and this workspace.
HP_TWIN_WS='$WS'
HP_TWIN_REPO='$REPO'
export HP_TWIN_WS HP_TWIN_REPO
# shellcheck disable=SC1091
. "\$HP_TWIN_WS/.venv/bin/activate"
_hp_prepend() { # _hp_prepend VAR DIR: put DIR first in the colon list VAR, once
    local cur="\${!1:-}"
    cur=":\$cur:"; cur="\${cur//:\$2:/:}"; cur="\${cur#:}"; cur="\${cur%:}"
    printf -v "\$1" '%s' "\$2\${cur:+:\$cur}"
    export "\$1"
}
# The wheels install into the venv prefix but set neither index path.
_hp_prepend AMENT_PREFIX_PATH "\$HP_TWIN_WS/.venv"
_hp_prepend CMAKE_PREFIX_PATH "\$HP_TWIN_WS/.venv"
# Shared libraries of the wheels; set here so that ros_wheels_bootstrapper.pth does not
# re-execute every Python process to set them (its guard variable says they are set).
for _hp_dir in "\$HP_TWIN_WS"/.venv/lib/python3.11/site-packages/ros_*.libs; do
    [ -d "\$_hp_dir" ] && _hp_prepend LD_LIBRARY_PATH "\$_hp_dir"
done
_hp_prepend LD_LIBRARY_PATH "\$HP_TWIN_WS/.venv/lib"
# The workspace's command-line tools (hp-record, hp-play, hp-score, hp-report, hp-launch, ...)
_hp_prepend PATH "\$HP_TWIN_WS/bin"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
unset _hp_dir
# shellcheck disable=SC1091
. "\$HP_TWIN_WS/install/setup.bash"
unset -f _hp_prepend
# Defaults that a value already in the environment overrides.
export RMW_IMPLEMENTATION="\${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Localhost-only discovery: a multi-host setup sets ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET.
export ROS_AUTOMATIC_DISCOVERY_RANGE="\${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# Fast DDS settings the ROS QoS does not cover (a reliable writer's heartbeat period): ros2_ws/fastdds.xml
export FASTDDS_DEFAULT_PROFILES_FILE="\${FASTDDS_DEFAULT_PROFILES_FILE:-\$HP_TWIN_WS/fastdds.xml}"
export ROS_LOG_DIR="\${ROS_LOG_DIR:-\$HP_TWIN_WS/log/ros}"
export PYTHONNOUSERSITE=1
# Python's bytecode cache (__pycache__, ignored by git) is written whatever the calling
# environment says: without it every node process compiles the twin's modules again (0.4 s a
# process here) and pytest rewrites every test module's asserts again (6 s a collection).
unset PYTHONDONTWRITEBYTECODE
EOF
if [[ -f "$ENV_SCRIPT" ]] && cmp -s "$env_tmp" "$ENV_SCRIPT"; then
    rm -f "$env_tmp"
else
    mv -f "$env_tmp" "$ENV_SCRIPT"
    did_work=1
fi

# >>> jit step
# ---------------------------------------------------------------- 7. jit (numba cache)
# hp_sim's kernels are compiled with cache=True; compiling them here (tens of seconds) spares
# every later process the compile. Skipped while hp_sim's sources and the venv are unchanged
# and the cache files are there; otherwise the old cache files are removed first (numba checks
# a cached kernel against its own file only, not against the kernels it calls).
jit_key="$(hash_files "$REPO"/hp_sim/hp_sim/*.py "$PIP_STAMP")"
if compgen -G "$REPO/hp_sim/hp_sim/__pycache__/*.nbi" >/dev/null && stamp_current "$JIT_STAMP" "$jit_key"; then
    :
else
    did_work=1
    t0=$SECONDS
    say "[jit] compiling hp_sim's numba kernels into their cache (log: $LOG_DIR/jit.log)"
    rm -f "$JIT_STAMP"
    run_logged "jit" "$LOG_DIR/jit.log" \
        "read the log: a kernel of hp_sim failed to compile; run 'python -m hp_sim.jit_cache' in the environment to see it." \
        bash -c 'set +u; . "$1"; set -u; exec python -m hp_sim.jit_cache' _ "$ENV_SCRIPT"
    echo "$jit_key" >"$JIT_STAMP"
    say "[jit] done in $((SECONDS - t0)) s"
fi
# <<< jit step

# ---------------------------------------------------------------- verify (after a change)
if [[ "$did_work" == 1 ]]; then
    verify_log="$LOG_DIR/verify.log"
    run_logged "verify" "$verify_log" \
        "the environment does not import; read the log, then re-run with --force (or --clean)." \
        bash -c 'set +u; . "$1"; set -u; exec python -c "
import rclpy, numpy, scipy, numba, yaml, mcap, hp_msgs.msg, hp_msgs.srv, hp_msgs.action
from ament_index_python.packages import get_package_share_directory
print(\"hp_msgs share:\", get_package_share_directory(\"hp_msgs\"))
print(\"rmw:\", rclpy.utilities.get_rmw_implementation_identifier())
"' _ "$ENV_SCRIPT"
    say "ready in $((SECONDS - t_start)) s. Environment: . $ENV_SCRIPT"
elif [[ "$QUIET" == 0 ]]; then
    say "up to date ($((SECONDS - t_start)) s). Environment: . $ENV_SCRIPT"
fi
