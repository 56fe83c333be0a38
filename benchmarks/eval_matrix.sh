#!/usr/bin/env bash
# The evaluation matrix behind the closing notes: every figure is `agentd run ... --json`, seeds fixed.
# Usage: bash benchmarks/eval_matrix.sh [OUT_DIR] [STAGE...]   (stages: only-local snupi faulty
# noisy localization jitter bidirectional lab policies mixed; default all but noisy, localization
# and jitter). Each run writes OUT_DIR/<name>.json.
# Takes about an hour on 2 cores. AGENTD="python -m agentd.cli" runs another checkout (with PYTHONPATH).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=${1:-benchmarks/results/eval}
shift || true
STAGES=${*:-only-local snupi faulty bidirectional lab mixed policies}
mkdir -p "$OUT"
TRIALS=${TRIALS:-25}
SEED=${SEED:-1}

run() { # name, then agentd run arguments
  local name=$1
  shift
  if [ -s "$OUT/$name.json" ]; then return; fi
  ${AGENTD:-agentd} run "$@" --trials "$TRIALS" --seed "$SEED" --json 2>/dev/null >"$OUT/$name.json.tmp"
  mv "$OUT/$name.json.tmp" "$OUT/$name.json"
  echo "$name done"
}

for stage in $STAGES; do
  case $stage in
  only-local | snupi)
    for sc in doorway intersection; do
      for n in 3 4 5 7 10; do run "$stage-$sc-$n" "$sc" --robots "$n" --planner "$stage"; done
    done
    ;;
  faulty | noisy | localization | jitter)
    for sc in doorway intersection; do
      for n in 3 4 5 7 10; do run "$stage-$sc-$n" "$sc" --robots "$n" --sensing "$stage"; done
    done
    ;;
  bidirectional)
    for n in 3 5 7 10; do run "snupi-doorway-swap-$n" doorway-swap --robots "$n"; done
    for n in 3 5 7 10; do run "snupi-intersection-4way-$n" intersection-4way --robots "$n"; done
    for n in 2 3 5 8; do run "snupi-hallway-$n" hallway --robots "$n"; done
    ;;
  lab)
    run "snupi-doorway-lab-3" doorway-lab --robots 3
    run "snupi-intersection-lab-4" intersection-lab --robots 4
    ;;
  policies)
    for sc in doorway intersection; do
      for n in 5 10; do
        run "inverse-sigma-$sc-$n" "$sc" --robots "$n" --speed-policy inverse-sigma
        run "headway-$sc-$n" "$sc" --robots "$n" --speed-policy headway
        run "gated-headway-$sc-$n" "$sc" --robots "$n" --speed-policy gated-headway
      done
    done
    ;;
  mixed)
    run "mixed-doorway-3" doorway --robots 3 --kind f110,jackal,spot
    run "mixed-doorway-6" doorway --robots 6 --kind f110,jackal,spot
    ;;
  *)
    echo "unknown stage $stage" >&2
    exit 2
    ;;
  esac
done
