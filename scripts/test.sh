#!/usr/bin/env bash
# Set up the venv (scripts/setup_venv.sh) and run the whole test suite against the INSTALLED
# package. Extra arguments go to pytest, e.g. `bash scripts/test.sh -k layout` or
# `bash scripts/test.sh test/test_installed.py` (named paths replace the default test/).
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${TIRE_SHELL_VENV:-${repo_root}/.venv}"
case "${venv}" in /*) ;; *) venv="${PWD}/${venv}" ;; esac
export TIRE_SHELL_VENV="${venv}"

# DDS stays on this machine: loopback only, and a domain of our own unless the caller chose one.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
# Tells test_installed.py that this run must import the package from the venv's site-packages.
export TIRE_SHELL_INSTALLED_TEST=1

bash "${repo_root}/scripts/setup_venv.sh"

# Lint first: a style error fails the run in seconds, before minutes of suite (test_lint.py
# runs the same check again inside the suite, for colcon test and direct pytest runs).
printf 'test: ruff check (ament rules, ruff.toml)\n'
if ! (cd "${repo_root}" && "${venv}/bin/ruff" check --config ruff.toml --no-cache --quiet \
      setup.py tire_shell_ros test bench launch scripts); then
  printf 'test: FAILED: ruff found style problems (above); `ruff check --fix` helps\n' >&2
  exit 1
fi

printf 'test: pytest on %s/test (ROS_DOMAIN_ID=%s, venv %s)\n' \
  "${repo_root}" "${ROS_DOMAIN_ID}" "${venv}"
cd "${repo_root}"
# The venv's pytest binary with importlib import mode: neither the repo root nor test/ is put
# on sys.path, so `import tire_shell_ros` resolves to the installed copy in site-packages.
# Any nonzero exit (failures, errors, or 5 = no test collected) fails the run.
# A hung test (say, a DDS wait) must not eat CI's whole budget: stop pytest with SIGINT, so it
# still prints what ran, after TIRE_SHELL_TEST_TIMEOUT seconds (the suite takes minutes).
limit_s="${TIRE_SHELL_TEST_TIMEOUT:-2400}"
extra=()
if [ "${CI:-}" = "true" ]; then
  extra+=(--durations=15)
fi
# Run test/ unless the arguments name test files or folders themselves.
targets=("${repo_root}/test")
for arg in "$@"; do
  if [ -e "${arg}" ] || [ -e "${arg%%::*}" ]; then
    targets=()
    break
  fi
done
status=0
timeout --signal=INT --kill-after=60 "${limit_s}" \
  "${venv}/bin/pytest" --import-mode=importlib -p no:cacheprovider -ra \
  --rootdir="${repo_root}" "${extra[@]}" "${targets[@]}" "$@" || status=$?
if [ "${status}" -eq 124 ]; then
  printf 'test: FAILED: the suite ran longer than %s s and was stopped\n' "${limit_s}" >&2
elif [ "${status}" -ne 0 ]; then
  printf 'test: FAILED (pytest exit %s)\n' "${status}" >&2
fi
exit "${status}"
