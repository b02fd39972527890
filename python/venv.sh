#!/usr/bin/env bash
# The venv of the Python package's tests, python/.venv: creates it if
# missing and installs into it what python/test.sh needs (maturin, numpy,
# pytest, python-control, the type checker and what the examples need to be
# checked: mypy, pandas, pandas-stubs, matplotlib; Dask's distributed, for
# the test of a sweep on a local cluster; zig, ziglang, for the
# wheel's link). Idempotent: once the installed set is the one below (a
# stamp file in the venv records it) it does nothing. scripts/test runs it
# in the background while cargo builds, python/test.sh again before it
# tests.
set -euo pipefail
cd "$(dirname "$0")"
venv=.venv
requirements=("maturin>=1.9.4,<2" numpy pytest control "mypy~=2.5.0" pandas pandas-stubs matplotlib ziglang distributed)
stamp="$venv/.voi-requirements"
if [ ! -x "$venv/bin/python" ]; then
  "${PYTHON:-python3}" -m venv "$venv"
fi
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "${requirements[*]}" ]; then
  exit 0
fi
"$venv/bin/python" -m pip --disable-pip-version-check install --quiet "${requirements[@]}"
printf '%s' "${requirements[*]}" >"$stamp"
