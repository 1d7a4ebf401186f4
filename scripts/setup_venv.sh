#!/usr/bin/env bash
# Set up (or refresh) the project's virtual environment and install tire_shell_ros into it.
#
# Idempotent: a second run only reinstalls the package from the current source. The venv lives
# at ${TIRE_SHELL_VENV:-<repo>/.venv}. The package is installed NON-editable, from a clean copy
# of the source tree, so tests and the demo run against exactly what setup.py installs (a file
# missing from data_files fails the suite instead of hiding behind the source tree).
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${TIRE_SHELL_VENV:-${repo_root}/.venv}"
case "${venv}" in /*) ;; *) venv="${PWD}/${venv}" ;; esac
python_bin="${TIRE_SHELL_PYTHON:-python3}"

step() { printf 'setup_venv: %s\n' "$*"; }
fail() { printf 'setup_venv: error: %s\n' "$*" >&2; exit 1; }

# Run a quiet command; on failure show its log, so the error is readable and nothing is lost.
run_logged() {
  local log
  log="$(mktemp)"
  if ! "$@" >"${log}" 2>&1; then
    tail -n 40 "${log}" >&2
    rm -f "${log}"
    return 1
  fi
  rm -f "${log}"
}

command -v "${python_bin}" >/dev/null 2>&1 \
  || fail "no '${python_bin}' on PATH; install Python 3.10+ or set TIRE_SHELL_PYTHON"
"${python_bin}" -c 'import sys; sys.exit(sys.version_info < (3, 10))' \
  || fail "$("${python_bin}" -V 2>&1) is too old; the ROS 2 Jazzy wheels need Python 3.10+"

if [ -x "${venv}/bin/python" ] && "${venv}/bin/python" -c 'import pip' >/dev/null 2>&1; then
  step "using existing venv ${venv} ($("${venv}/bin/python" -V 2>&1))"
else
  step "creating venv ${venv} with $("${python_bin}" -V 2>&1)"
  rm -rf "${venv}"
  run_logged "${python_bin}" -m venv "${venv}" \
    || fail "could not create the venv at ${venv} (is the python venv module installed?)"
fi

pip=("${venv}/bin/python" -m pip --disable-pip-version-check --no-input)

step "installing pinned requirements (requirements.txt)"
run_logged "${pip[@]}" install -r "${repo_root}/requirements.txt" \
  || fail "pip could not install requirements.txt into ${venv} (see the pip output above)"

# Build from a fresh copy: setuptools keeps stale files in an in-tree build/lib, which would
# install files that no longer exist in the source.
stage="$(mktemp -d "${TMPDIR:-/tmp}/tire_shell_src.XXXXXX")"
trap 'rm -rf "${stage}"' EXIT
step "installing tire_shell_ros (non-editable) from ${repo_root}"
excludes=(--exclude=./.git --exclude=./.venv)
case "${venv}" in
  "${repo_root}"/*) excludes+=("--exclude=./${venv#"${repo_root}"/}") ;;
esac
tar -C "${repo_root}" -cf - "${excludes[@]}" \
    --exclude=./build --exclude=./install --exclude=./log --exclude=./out \
    --exclude='*.egg-info' --exclude=__pycache__ --exclude=.pytest_cache \
    --exclude=.hypothesis --exclude=.ruff_cache . \
  | tar -C "${stage}" -xf -
run_logged "${pip[@]}" install --no-deps --no-build-isolation --force-reinstall "${stage}" \
  || fail "pip could not install the package from ${repo_root} (see the pip output above)"

step "checking the installed package imports"
(cd / && "${venv}/bin/python" -c 'import tire_shell_ros') \
  || fail "tire_shell_ros does not import from ${venv}"
step "ready: ${venv}"
