#!/usr/bin/env bash
# Build/refresh the venv, then run the main job: rlga demo [args...]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup_venv.sh
# shellcheck source=scripts/ros_env.sh
. scripts/ros_env.sh
exec .venv/bin/rlga demo "$@"
