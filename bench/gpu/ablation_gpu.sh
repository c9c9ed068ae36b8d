#!/usr/bin/env bash
# The ablation of the paper's claims on one GPU, in at most 8 minutes on one H100 (bench/gpu/ablation_gpu.py):
# seven rows x up to 8 seeds at 128 x 256, batch 8, 1500 steps (the CPU ablation: 64 x 128,
# batch 4, see bench/results/ablation.md), plus the learning curve (two rows, two seeds, 3000 steps).
#
# Before (on the CPU machine: the device has neither open3d nor joblib):
#   python bench/gpu/ablation_gpu_data.py --reuse runs/ablation --height 128 --width 256    # -> data/ablation_gpu/carry (< 60 MiB)
# or, for density versus artifacts (raw, audited, filtered and annotated targets, released recipe, nearest-resized;
# bench/results/ablation.md, "Density versus artifacts"; the carry's manifest tells the GPU script the rows and the rule):
#   python bench/gpu/ablation_gpu_data.py --reuse runs/density --study density --target-resize nearest --height 128 --width 256
# then copy the working tree with data/ablation_gpu/carry to the GPU machine and run there, within 9 minutes:
#   bash bench/gpu/ablation_gpu.sh
# Afterwards, on the CPU machine: python bench/gpu/ablation_gpu.py table OUT/ablation_gpu   (scipy's tests)
# and put its ablation.md (it names the card) beside the CPU table in bench/results/ablation.md.
#
# Environment: OUT (default ./ablation_gpu_out), CARRY (data/ablation_gpu/carry), PYTHON (python3),
# DEVICE (cuda; `DEVICE=cpu STEPS=4 CURVE_STEPS=4 SEEDS="0 1" BATCH=2 PARALLEL=2 DEADLINE=900` rehearses it on a CPU),
# STEPS (1500), CURVE_STEPS (3000), SEEDS ("0 1 2 3 4 5 6 7"), BATCH (8), PARALLEL (8), DEADLINE (400 s of training).
set -u
cd "$(dirname "$0")/../.."
REPO=$(pwd)
OUT=${OUT:-$REPO/ablation_gpu_out}
CARRY=${CARRY:-$REPO/data/ablation_gpu/carry}
PYTHON=${PYTHON:-python3}
DEVICE=${DEVICE:-cuda}
STEPS=${STEPS:-1500}
CURVE_STEPS=${CURVE_STEPS:-3000}
SEEDS=${SEEDS:-0 1 2 3 4 5 6 7}
PARALLEL=${PARALLEL:-8}
DEADLINE=${DEADLINE:-400}
BATCH=${BATCH:-8}
export PYTHONPATH=$REPO${PYTHONPATH:+:$PYTHONPATH}
WORK=$(mktemp -d)
mkdir -p "$OUT"
{
  echo "# GPU ablation ($(date -u +%FT%TZ))"
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no nvidia-smi"
  "$PYTHON" -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available())"
} | tee "$OUT/summary.txt"
"$PYTHON" bench/gpu/ablation_gpu.py restore "$CARRY" "$WORK" 2>&1 | tee -a "$OUT/summary.txt" || exit 2
# shellcheck disable=SC2086
"$PYTHON" bench/gpu/ablation_gpu.py run "$WORK" "$OUT/ablation_gpu" --device "$DEVICE" --steps "$STEPS" --curve-steps "$CURVE_STEPS" \
    --curve-every $(( CURVE_STEPS / 12 > 0 ? CURVE_STEPS / 12 : 1 )) --seeds $SEEDS --batch "$BATCH" --parallel "$PARALLEL" --deadline "$DEADLINE" \
    2>&1 | tee -a "$OUT/summary.txt"
# The trained weights stay behind (the run's files come back without them: 45 MB each).
find "$OUT/ablation_gpu/runs" \( -name '*.pt' -o -name 'events.out.*' \) -delete
rm -rf "$WORK"
