#!/usr/bin/env bash
# Rust against the NumPy/SciPy baseline on the same problem, in one run:
# the default DP sweep (paper preset, 11 θ, grid 65; solves) and a Monte
# Carlo of VoIP (1000 trials). Prints both times, the ratios and the
# largest relative difference of the optimal costs.
#
#   benches/compare.sh [REPEATS]
set -euo pipefail
cd "$(dirname "$0")/.."
repeats="${1:-5}"
python3 -c "import numpy, scipy" 2>/dev/null || python3 -m pip install --quiet numpy scipy
cargo build --release --quiet -p voi-experiments --example baseline_problem
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
target/release/examples/baseline_problem "$tmp/problem.npz" "$repeats" > "$tmp/rust.json"
python3 benches/python/baseline.py "$tmp/problem.npz" "$tmp/rust.json" "$repeats"
