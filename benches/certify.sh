#!/usr/bin/env bash
# The certified interval beyond the grid (issue 29): `certify` on the 6- and
# 12-state presets at every θ of their sweep, ROUNDS times; prints per
# preset and θ the bound ± se, the best policy, the interval's width (a
# share of the bound, with its se) and the median seconds a θ took (the
# whole certify call: fit, bound, tuned search, every policy).
#
#   benches/certify.sh [ROUNDS] [THETAS]     (default 3 rounds, θ = 0.3 1 3)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds="${1:-3}"
thetas="${2:-0.3 1 3}"
cargo build --release --quiet --bin certify
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
args=()
for t in $thetas; do args+=(--theta "$t"); done
for preset in mass_chain_3 mass_chain_6; do
  for r in $(seq 1 "$rounds"); do
    target/release/certify --preset "$preset" "${args[@]}" --quiet \
      --out "$tmp/$preset-$r" > /dev/null
  done
done
python3 - "$tmp" "$rounds" <<'PY'
import json, statistics, sys
tmp, rounds = sys.argv[1], int(sys.argv[2])
print(f"{'preset':<14}{'theta':>7}{'bound':>11}{'± se':>9}  {'best':<12}{'width %':>9}{'± %':>7}{'median s':>10}{'range s':>14}")
for preset in ["mass_chain_3", "mass_chain_6"]:
    runs = [json.load(open(f"{tmp}/{preset}-{r}/summary.json")) for r in range(1, rounds + 1)]
    for i, c in enumerate(runs[0]["results"]):
        secs = [run["results"][i]["seconds"] for run in runs]
        print(f"{preset:<14}{c['theta']:>7g}{c['lower_bound']:>11.5f}{c['lower_bound_se']:>9.1e}  "
              f"{c['best']:<12}{100 * c['width_relative']:>9.3f}{100 * c['width_relative_se']:>7.3f}"
              f"{statistics.median(secs):>10.1f}{min(secs):>7.1f}-{max(secs):.1f}")
PY
