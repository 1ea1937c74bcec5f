#!/usr/bin/env bash
# Build/refresh the venv, then run the main job: rlga demo [args...]
# Exit code = rlga demo's (README "Exit codes"): 0 converged, 3 not converged within the budget
# (policy and plot saved either way), 2 bad input, 1 a node or a save failed, 130 interrupted.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup_venv.sh
# shellcheck source=scripts/ros_env.sh
. scripts/ros_env.sh
exec .venv/bin/rlga demo "$@"
