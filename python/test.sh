#!/usr/bin/env bash
# The Python package's tests, on a fresh machine or again: creates (or
# reuses) the venv python/.venv, installs maturin, numpy, pytest and
# python-control into it, builds the release binaries the tests compare
# against, builds and installs the package (pip install ./python, with the
# workspace's target/ so the compiled release dependencies are reused) and
# runs pytest. Idempotent.
set -euo pipefail
cd "$(dirname "$0")"
venv=.venv
if [ ! -x "$venv/bin/python" ]; then
  "${PYTHON:-python3}" -m venv "$venv"
fi
pip() { "$venv/bin/python" -m pip --disable-pip-version-check "$@"; }
pip install --quiet "maturin>=1.9.4,<2" numpy pytest control
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$(cd .. && pwd)/target}"
# The CLI the tests check the module against, from these sources.
(cd .. && nice -n 10 cargo build --release --quiet --bin dp_solve --bin simulate)
# The package, rebuilt from these sources (maturin from the venv, so no
# isolated build environment is downloaded).
PATH="$PWD/$venv/bin:$PATH" nice -n 10 "$venv/bin/python" -m pip --disable-pip-version-check \
  install --quiet --no-build-isolation --force-reinstall --no-deps .
exec "$venv/bin/python" -m pytest -q -p no:cacheprovider tests "$@"
