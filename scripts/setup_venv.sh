#!/usr/bin/env bash
# Create or refresh the project venv (.venv) with pinned versions. Idempotent.
#
#   bash scripts/setup_venv.sh                 # extras ros,plots,test
#   bash scripts/setup_venv.sh experiments     # ... plus more extras (space or comma separated)
#
# Versions come from requirements/constraints.txt (the only place with pins). The install is
# skipped when a stamp in the venv matches the hash of the constraints, setup.py, setup.cfg,
# package.xml, the config/ file list, the extras and the Python version.
# Env: PYTHON (interpreter, default python3), RLGA_VENV (default <repo>/.venv).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${RLGA_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"
CONSTRAINTS="$ROOT/requirements/constraints.txt"
STAMP="$VENV/.rlga_ros_stamp"

log() { printf '[setup_venv] %s\n' "$*" >&2; }
die() { printf '[setup_venv] ERROR: %s\n' "$*" >&2; exit 1; }

extras="ros,plots,test"
for arg in "$@"; do
  for e in ${arg//,/ }; do
    case ",$extras," in *",$e,"*) ;; *) extras="$extras,$e" ;; esac
  done
done

as_root() {
  if [ "$(id -u)" = 0 ]; then "$@"
  elif command -v sudo >/dev/null 2>&1; then sudo "$@"
  else return 1
  fi
}

# --- 1. an interpreter that can make venvs (Debian ships venv/ensurepip in python3-venv) ---
command -v "$PY" >/dev/null 2>&1 || die "$PY not found; install Python 3.11 (Debian 12: apt-get install python3)"
can_venv() { "$PY" -c 'import venv, ensurepip, sys; sys.exit(ensurepip.version() is None)' >/dev/null 2>&1; }
if ! can_venv; then
  log "$PY cannot create venvs (no ensurepip): installing python3-venv with apt-get"
  if ! command -v apt-get >/dev/null 2>&1; then
    die "no apt-get here: install the venv module for $PY by hand"
  fi
  pyver="$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
  if ! as_root env DEBIAN_FRONTEND=noninteractive apt-get update -qq \
     || ! as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
          python3-venv "python${pyver}-venv" >/dev/null; then
    die "could not install python3-venv (need root or sudo). Run as root: apt-get install -y python3-venv"
  fi
  can_venv || die "python3-venv installed but $PY still has no ensurepip (is $PY Debian's python3?)"
fi

# --- 2. stamp check ---
stamp_of() {
  {
    cat "$CONSTRAINTS" "$ROOT/setup.py" "$ROOT/setup.cfg" "$ROOT/package.xml"
    (cd "$ROOT" && find config -type f ! -name '.*' 2>/dev/null | LC_ALL=C sort)
    echo "extras=$extras"
    "$PY" -c 'import sys; print(sys.version)'
  } | sha256sum | cut -d' ' -f1
}
want="$(stamp_of)"
if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ] \
   && "$VENV/bin/python" -c 'import rlga_ros' >/dev/null 2>&1; then
  log "venv up to date ($VENV, extras: $extras)"
  exit 0
fi

# --- 3. (re)create the venv if it is missing or broken ---
start=$SECONDS
if [ -d "$VENV" ] && ! "$VENV/bin/python" -m pip --version >/dev/null 2>&1; then
  log "removing broken venv $VENV"
  rm -rf "$VENV"
fi
if [ ! -d "$VENV" ]; then
  log "creating venv $VENV with $("$PY" -V 2>&1)"
  "$PY" -m venv "$VENV"
fi
rm -f "$STAMP"

# pip, minus this machine's noise about configured index folders that do not exist.
pip() {
  "$VENV/bin/python" -m pip --disable-pip-version-check --no-input "$@" 2>&1 \
    | { grep -v "^WARNING: Location '.*' is ignored: it is neither a file nor a directory" || true; }
  return "${PIPESTATUS[0]}"
}
log "installing pinned pip/setuptools/wheel"
pip install -q -c "$CONSTRAINTS" --upgrade pip setuptools wheel
# --no-build-isolation: build with the pinned setuptools just installed (no unpinned download).
log "installing rlga_ros (editable) with extras [$extras] ... (first run: ~30 s)"
pip install -q -c "$CONSTRAINTS" --no-build-isolation -e "$ROOT[$extras]"
"$VENV/bin/python" -c 'import rlga_ros' || die "rlga_ros is not importable from $VENV"
# compile the numba kernels of the judge once now (into numba's cache), so the first demo, test or check
# does not pay for it (docs/PERFORMANCE.md, "JIT"); a failure here only means they compile on first use
log "compiling the numba kernels of the judge and of the compiled learning loop (first run: ~20 s CPU)"
"$VENV/bin/python" -c 'from rlga_ros.core import compiled, learning; compiled.warm_up(); learning.warm_up_compiled()' \
  || log "warning: numba kernels did not compile now; they will on first use"
echo "$want" > "$STAMP"
log "done in $((SECONDS - start)) s ($VENV)"
