#!/usr/bin/env bash
# Train TD3, SAC and SL on the same benchmark with the same budget, seed and saliency model G, then
# write the comparison table (the shape of the thesis' Table 5.1).
#
#   bash train/compare_learners.sh BENCH OUT [extra --set overrides...]
#   e.g. bash train/compare_learners.sh bench runs --set train.epochs=10
#   SEEDS="0 1 2" bash train/compare_learners.sh bench runs   # each learner once per seed
#
# Per seed, G is trained once (in the TD3 run) and reused by the others, so the learners see identical
# states. With several seeds each column of OUT/compare.md is the mean over the seeds with its min-max
# range: one short RL run says little on its own. Runs go to OUT/<learner> (one seed) or
# OUT/<learner>_s<seed>.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: [SEEDS=\"0 1 2\"] $0 BENCH OUT [--set key=value ...]" >&2
  exit 2
fi
bench=$1 out=$2
shift 2
here=$(cd "$(dirname "$0")" && pwd)
read -r -a seeds <<< "${SEEDS:-0}"
if [ ${#seeds[@]} -eq 0 ]; then
  echo "$0: SEEDS is empty; give seeds like SEEDS=\"0 1 2\"" >&2
  exit 2
fi
for arg in "$@"; do
  case $arg in
    seed=*) echo "$0: give seeds with SEEDS=\"...\", not --set seed=" >&2; exit 2 ;;
  esac
done
mkdir -p "$out"
runs=() names=()
for seed in "${seeds[@]}"; do
  suffix=""
  [ ${#seeds[@]} -gt 1 ] && suffix="_s$seed"
  drivex train --config "$here/td3_lite.yaml" --data "$bench" --out "$out/td3$suffix" --set seed="$seed" "$@"
  for learner in sac sl; do
    drivex train --config "$here/${learner}_lite.yaml" --data "$bench" --out "$out/$learner$suffix" \
      --set seed="$seed" --set saliency.weights="$out/td3$suffix/saliency.pt" "$@"
  done
  runs+=("$out/td3$suffix" "$out/sac$suffix" "$out/sl$suffix")
  names+=(TD3 SAC SL)
done
drivex compare "${runs[@]}" --data "$bench" --names "$(IFS=,; echo "${names[*]}")" --out "$out"
