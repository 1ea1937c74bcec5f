#!/usr/bin/env bash
# Build/refresh the venv, then run the whole test suite on localhost-only DDS.
#   bash scripts/test.sh [pytest args...]     e.g. bash scripts/test.sh -k smoke, or test/test_replay.py
# Env: RLGA_TEST_TIMEOUT (seconds per test, default 300).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup_venv.sh
# shellcheck source=scripts/ros_env.sh
. scripts/ros_env.sh
echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID RLGA_TEST_DOMAINS=${RLGA_TEST_DOMAINS:-$ROS_DOMAIN_ID+0..3} ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE FASTRTPS_DEFAULT_PROFILES_FILE=${FASTRTPS_DEFAULT_PROFILES_FILE:-}" >&2
# style first (seconds): ruff.toml, applied once to the whole tree; a finding fails the run, after the tests
lint=0
.venv/bin/ruff format --check --quiet rlga_ros test scripts launch setup.py || lint=$?
.venv/bin/ruff check --quiet rlga_ros test scripts launch setup.py || lint=$?
[ "$lint" -eq 0 ] || echo "[test] ruff found style problems (above): .venv/bin/ruff format . && .venv/bin/ruff check --fix ." >&2
# the whole test/ directory unless the arguments name test files or directories of their own
# (bash scripts/test.sh test/test_x.py::case runs just that; -k EXPR still filters the whole suite)
where=test
for arg in "$@"; do
  case "$arg" in -*) continue ;; esac
  [ -e "${arg%%::*}" ] && where=
done
rc=0
.venv/bin/python -m pytest -q --timeout="${RLGA_TEST_TIMEOUT:-300}" $where "$@" || rc=$?
if [ "$rc" -eq 5 ]; then
  echo "[test] FAILED: pytest collected no tests (exit 5). A run with no tests is a failure." >&2
  exit 1
fi
if [ "$rc" -eq 0 ] && [ "$lint" -ne 0 ]; then
  echo "[test] FAILED: the tests passed but ruff did not (see above)." >&2
  exit 1
fi
exit "$rc"
