#!/usr/bin/env bash
# Train TD3, SAC and SL on the same benchmark with the same budget, seed and saliency model G, then
# write the comparison table (the shape of the thesis' Table 5.1).
#
#   bash train/compare_learners.sh BENCH OUT [extra --set overrides...]
#   e.g. bash train/compare_learners.sh bench runs --set train.epochs=10
#
# G is trained once (in the TD3 run) and reused by the others, so the learners see identical states.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 BENCH OUT [--set key=value ...]" >&2
  exit 2
fi
bench=$1 out=$2
shift 2
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out"
drivex train --config "$here/td3_lite.yaml" --data "$bench" --out "$out/td3" "$@"
for learner in sac sl; do
  drivex train --config "$here/${learner}_lite.yaml" --data "$bench" --out "$out/$learner" \
    --set saliency.weights="$out/td3/saliency.pt" "$@"
done
drivex compare "$out/td3" "$out/sac" "$out/sl" --data "$bench" --names TD3,SAC,SL --out "$out"
