#!/usr/bin/env bash
# Issue 13's GPU check, on one GPU, in under 8 minutes:
#   1. mlnet 480x640 explain and environment steps/s in fp32 eager vs bf16 / fp16 autocast + channels-last
#   2. a short td3_mlnet training run (1 epoch, 8 clips, G random: this times the loop, it trains nothing useful)
#      (validated on the testing split: the 12-clip benchmark's validation split has a single, non-accident clip)
# Usage: bash train/gpu_check.sh [WORK_DIR]      (prints the figures; WORK_DIR keeps the files)
set -euo pipefail
cd "$(dirname "$0")/.."
WORK="${1:-$(mktemp -d)}"
mkdir -p "$WORK"
export RERUN_ANALYTICS=0
python - <<'PY'
import torch, sys
if not torch.cuda.is_available():
    sys.exit("gpu_check: no CUDA GPU visible to torch")
print("gpu:", torch.cuda.get_device_name(0), "| torch", torch.__version__, "| bf16:", torch.cuda.is_bf16_supported())
PY
start=$(date +%s)
timeout 300 python train/gpu_check.py "$WORK" | tee "$WORK/gpu_check.json"

# A random MLNet as saliency.weights (the recipe would otherwise pretrain G for 25 epochs).
python - "$WORK" <<'PY'
import sys, torch
from pathlib import Path
from drivex.attention.saliency import build_saliency_model, save_saliency_weights
torch.manual_seed(0)
save_saliency_weights(build_saliency_model("mlnet", (480, 640)), Path(sys.argv[1]) / "mlnet_random.pt")
PY
t0=$(date +%s)
timeout 240 python -m drivex train --config train/td3_mlnet.yaml --data "$WORK/bench" --out "$WORK/td3_mlnet" --force \
  --set saliency.weights="$WORK/mlnet_random.pt" --set train.epochs=1 --set train.max_train_clips=10 \
  --set train.val_split=testing --set env.cache=memory --set train.precision=auto --quiet
echo "td3_mlnet: 1 epoch on the 8 training clips (+3 testing clips validated) in $(( $(date +%s) - t0 )) s"
tail -n 1 "$WORK/td3_mlnet/metrics.jsonl"
echo "gpu_check total: $(( $(date +%s) - start )) s"
