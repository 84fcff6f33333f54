#!/usr/bin/env bash
# Train an ensemble of one recipe and score it: MEMBERS runs (default 3) with seeds SEED, SEED+1, ...
# (default 0) and EPOCHS epochs each (default 6), sharing one G (trained in the first run, read by the
# others), then `drivex eval` of all of them together on BENCH's testing split (each member plays every
# clip on its own; the ensemble's score and fixation are the mean of theirs).
#
#   bash train/ensemble.sh BENCH OUT [--set key=value ...]
#   MEMBERS=5 SEED=10 CONFIG=train/sac_lite.yaml bash train/ensemble.sh bench runs/ens
#
# Members go to OUT/m0, OUT/m1, ...; the ensemble's report to OUT/eval_testing. The members are
# independent runs, trained one after another here; on several machines train them apart (the same
# --set seed=... and saliency.weights=OUT/m0/saliency.pt) and give them all to `drivex eval`.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: [MEMBERS=3] [SEED=0] [EPOCHS=6] [CONFIG=recipe.yaml] $0 BENCH OUT [--set key=value ...]" >&2
  exit 2
fi
bench=$1 out=$2
shift 2
here=$(cd "$(dirname "$0")" && pwd)
config=${CONFIG:-$here/td3_lite.yaml} members=${MEMBERS:-3} seed=${SEED:-0} epochs=${EPOCHS:-6}
for value in "$members" "$seed" "$epochs"; do
  if ! [[ $value =~ ^[0-9]+$ ]]; then
    echo "$0: MEMBERS, SEED and EPOCHS must be whole numbers, got '$value'" >&2
    exit 2
  fi
done
if [ "$members" -lt 2 ] || [ "$epochs" -lt 1 ]; then
  echo "$0: an ensemble needs MEMBERS >= 2 and EPOCHS >= 1" >&2
  exit 2
fi
for arg in "$@"; do
  case $arg in
    seed=*|saliency.weights=*) echo "$0: give the seed with SEED=...; the members share the first one's G" >&2; exit 2 ;;
  esac
done
mkdir -p "$out"
runs=()
for ((k = 0; k < members; k++)); do
  shared=()
  [ "$k" -gt 0 ] && shared=(--set saliency.weights="$out/m0/saliency.pt")
  drivex train --config "$config" --data "$bench" --out "$out/m$k" --set seed=$((seed + k)) \
    --set train.epochs="$epochs" "${shared[@]}" "$@"
  runs+=("$out/m$k")
done
drivex eval "${runs[@]}" --data "$bench" --out "$out/eval_testing"
