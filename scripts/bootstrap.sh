# shellcheck shell=bash
# Shared set-up for ./run.sh and ./test.sh: source it, do not run it.
#
#  - creates the virtual environment .venv (with $PYTHON, default python3) if missing;
#  - installs requirements/{ros-jazzy,python,dev}.txt when their content changed
#    (the hash of what was last installed is kept in .venv/);
#  - installs this package with `pip install --no-deps --no-build-isolation .` every time.
#    Not editable: an editable install has none of setup.py's data_files (ament resource
#    marker, package.xml, config), so the ament index could not find the package;
#  - exports the environment that every process here runs with (DDS kept on this machine).
#
# Needs no standard input; behaves the same with CI=true.

# --- Environment first, before anything can start rclpy. ---------------------------------
# Discovery stays on this machine: Jazzy's default range (the subnet) multicasts on the
# network interface.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export MPLBACKEND=Agg
export PIP_NO_INPUT=1
export PIP_DISABLE_PIP_VERSION_CHECK=1

DT_REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DT_VENV="$DT_REPO/.venv"
DT_PYTHON="${PYTHON:-python3}"

_dt_log() { printf 'bootstrap: %s\n' "$*" >&2; }

# One bootstrap at a time for this checkout (./run.sh and ./test.sh may start together).
if command -v flock >/dev/null 2>&1; then
    _dt_lock="${TMPDIR:-/tmp}/drillstring_twin-bootstrap-$(printf '%s' "$DT_REPO" | sha256sum | cut -c1-16).lock"
    exec 9>"$_dt_lock"
    flock 9
fi

# --- The virtual environment. -------------------------------------------------------------
if ! "$DT_VENV/bin/python" -c 'import sys' >/dev/null 2>&1; then
    if [ -e "$DT_VENV" ]; then
        _dt_log "$DT_VENV is not a working virtual environment; recreating it"
        rm -rf -- "$DT_VENV"
    fi
    command -v "$DT_PYTHON" >/dev/null 2>&1 || {
        _dt_log "no '$DT_PYTHON' on PATH (set PYTHON to a Python 3.11 interpreter)"
        return 1 2>/dev/null || exit 1
    }
    _dt_log "creating $DT_VENV with $("$DT_PYTHON" -c 'import sys; print(sys.executable, sys.version.split()[0])')"
    "$DT_PYTHON" -m venv "$DT_VENV"
fi

_dt_pyver="$("$DT_VENV/bin/python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
if [ "$_dt_pyver" != "3.11" ]; then
    _dt_log "warning: .venv has Python $_dt_pyver; the pins are made for Python 3.11"
fi

export VIRTUAL_ENV="$DT_VENV"
export PATH="$VIRTUAL_ENV/bin:$PATH"
unset PYTHONHOME
export PYTHONNOUSERSITE=1
case ":${AMENT_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
export NUMBA_CACHE_DIR="$DT_VENV/numba-cache"
mkdir -p "$NUMBA_CACHE_DIR"

# --- Pinned requirements, only when they changed. -----------------------------------------
_dt_reqs=("$DT_REPO/requirements/ros-jazzy.txt" "$DT_REPO/requirements/python.txt" "$DT_REPO/requirements/dev.txt")
_dt_hash="$( { printf 'python %s\n' "$_dt_pyver"; cat "${_dt_reqs[@]}"; } | sha256sum | cut -d' ' -f1)"
_dt_hash_file="$DT_VENV/.requirements.sha256"
if [ "$(cat "$_dt_hash_file" 2>/dev/null)" != "$_dt_hash" ]; then
    _dt_log "installing pinned requirements (requirements/*.txt changed or first run)"
    _dt_start=$SECONDS
    "$DT_VENV/bin/python" -m pip install --quiet --no-input \
        -r "${_dt_reqs[0]}" -r "${_dt_reqs[1]}" -r "${_dt_reqs[2]}"
    "$DT_VENV/bin/python" -m pip freeze --all >"$DT_VENV/.pip-freeze.txt"
    printf '%s\n' "$_dt_hash" >"$_dt_hash_file"
    _dt_log "requirements installed in $((SECONDS - _dt_start)) s"
fi

# --- This package, every time (not editable, see above). ----------------------------------
# setuptools builds in the source tree: drop its previous output so that a module deleted
# from the source cannot linger in the installed copy. (colcon uses build/<package>/.)
rm -rf -- "$DT_REPO/build/lib" "$DT_REPO"/build/bdist.*
"$DT_VENV/bin/python" -m pip install --quiet --no-input --no-deps --no-build-isolation \
    --force-reinstall "$DT_REPO"

if command -v flock >/dev/null 2>&1; then
    flock -u 9
    exec 9>&-
fi
unset _dt_lock _dt_pyver _dt_reqs _dt_hash _dt_hash_file _dt_start
