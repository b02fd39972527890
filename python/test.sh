#!/usr/bin/env bash
# The Python package's tests, on a fresh machine or again: creates (or
# reuses) the venv python/.venv with what the tests need (python/venv.sh),
# builds the release binaries the tests compare against, builds ONE
# wheel of the package (the stable ABI, cp39-abi3, manylinux_2_17 on
# Linux; with the workspace's target/, so the compiled release
# dependencies are reused), installs that wheel into the venv and runs
# pytest with its path in VOI_WHEEL (tests/test_packaging.py installs it
# again into a fresh venv without Rust). Idempotent.
set -euo pipefail
cd "$(dirname "$0")"
venv=.venv
./venv.sh
pip() { "$venv/bin/python" -m pip --disable-pip-version-check "$@"; }
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$(cd .. && pwd)/target}"
# The CLI the tests check the module against, from these sources.
(cd .. && nice -n 10 cargo build --release --quiet --bin dp_solve --bin simulate --bin certify)
# The package, rebuilt from these sources as one wheel (maturin from the
# venv, so no isolated build environment is downloaded). On Linux its
# extension is linked by zig against glibc 2.17's symbols, so that the
# wheel is manylinux_2_17 (glibc >= 2.17) rather than tied to this
# machine's glibc (2.36 gives manylinux_2_34); only that last link goes
# through zig (a rustc flag of the package's own crate, after --), so the
# compiled dependencies are reused as they are.
wheels="$CARGO_TARGET_DIR/python-wheel"
rm -rf "$wheels"
link=()
if [ "$(uname -s)" = Linux ]; then
  zigcc="$PWD/$venv/zig-cc-glibc-2.17"
  printf '#!/bin/sh\nexec "%s" zig cc -- -target %s-linux-gnu.2.17 "$@"\n' \
    "$PWD/$venv/bin/maturin" "$(uname -m)" >"$zigcc"
  chmod +x "$zigcc"
  link=(--compatibility manylinux2014 -- -C "linker=$zigcc")
fi
PATH="$PWD/$venv/bin:$PATH" nice -n 10 "$venv/bin/maturin" build --quiet --release \
  --interpreter "$venv/bin/python" --out "$wheels" ${link[@]+"${link[@]}"}
shopt -s nullglob
built=("$wheels"/voi-*.whl)
if [ "${#built[@]}" -ne 1 ]; then
  echo "expected one wheel in $wheels, found ${#built[@]}" >&2
  exit 1
fi
wheel="${built[0]}"
echo "wheel: $(basename "$wheel")"
pip install --quiet --force-reinstall --no-deps "$wheel"
# VOI_TEST_SH: the packaging and typing tests fail, not skip, without
# their wheel or mypy. mypy keeps its cache in the venv.
export VOI_WHEEL="$wheel" VOI_TEST_SH=1 MYPY_CACHE_DIR="$PWD/$venv/mypy-cache"
exec "$venv/bin/python" -m pytest -q -p no:cacheprovider tests "$@"
