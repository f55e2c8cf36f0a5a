#!/usr/bin/env bash
# StartLab's two commands (see README):
#   ./startlab.sh up     install if needed, then start StartLab on the embedded default
#   ./startlab.sh test   install if needed, then run the test suite
# Anything else is passed to the `startlab` CLI, e.g. ./startlab.sh db upgrade
set -euo pipefail
cd "$(dirname "$0")"
VENV="${STARTLAB_VENV:-.venv}"

find_python() {
  for py in python3.11 python3; do
    if command -v "$py" >/dev/null 2>&1 &&
       "$py" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      echo "$py"; return 0
    fi
  done
  echo "StartLab needs Python 3.11 (python3.11 or python3 on PATH)." >&2
  return 1
}

ensure_installed() {
  # Reinstall whenever pyproject.toml changes (its hash names the stamp file).
  local stamp="$VENV/.installed-$(sha256sum pyproject.toml | cut -c1-16)"
  [ -f "$stamp" ] && return 0
  local py; py="$(find_python)"
  echo "installing StartLab into $VENV (first run takes a minute) ..." >&2
  [ -x "$VENV/bin/python" ] || "$py" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -qq --upgrade pip setuptools wheel
  "$VENV/bin/python" -m pip install -qq -e ".[dev,viewer]"
  rm -f "$VENV"/.installed-*
  touch "$stamp"
}

ensure_mkl() {
  # Optional: Intel MKL PARDISO as IPOPT's linear solver (STARTLAB_LINEAR_SOLVER=pardiso,
  # worker/ocp/pardiso.py), installed without its dependencies (the sequential layer only);
  # `ensure_mkl always` for the tests, which cover that path too.
  [ "${1:-}" = "always" ] || [ "${STARTLAB_LINEAR_SOLVER:-mumps}" = "pardiso" ] || return 0
  ls "$VENV"/lib/libmkl_rt.so* >/dev/null 2>&1 ||
    "$VENV/bin/python" -m pip install -qq --no-deps "mkl==2026.2.2"
  "$VENV/bin/python" -c 'from worker.ocp.pardiso import pardiso_library as p; print("PARDISO:", p() or "unavailable, using MUMPS")' >&2
}

export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
cmd="${1:-help}"
[ $# -gt 0 ] && shift
case "$cmd" in
  up)   ensure_installed; ensure_mkl; exec "$VENV/bin/startlab" up "$@" ;;
  test) ensure_installed; ensure_mkl always; exec "$VENV/bin/python" -m pytest -n "${STARTLAB_TEST_WORKERS:-2}" --dist loadfile "$@" ;;
  help|-h|--help)
        sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//' ;;
  *)    ensure_installed; exec "$VENV/bin/startlab" "$cmd" "$@" ;;
esac
