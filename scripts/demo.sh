#!/usr/bin/env bash
# Set up the venv (scripts/setup_venv.sh) and run the demo on the embedded defaults: build the
# default lookup table, replay bags/sample_drive through the node, record the outputs to MCAP,
# print a summary and write a plot, all under out/demo/. Extra arguments go to `tire-shell demo`.
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${TIRE_SHELL_VENV:-${repo_root}/.venv}"
case "${venv}" in /*) ;; *) venv="${PWD}/${venv}" ;; esac
export TIRE_SHELL_VENV="${venv}"

# DDS stays on this machine: loopback only, and a domain of our own unless the caller chose one.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
# matplotlib must not look for a display.
export MPLBACKEND="${MPLBACKEND:-Agg}"

bash "${repo_root}/scripts/setup_venv.sh"

cd "${repo_root}"
printf 'demo: tire-shell demo --output-dir out/demo\n'
exec "${venv}/bin/tire-shell" demo --output-dir "${repo_root}/out/demo" "$@"
