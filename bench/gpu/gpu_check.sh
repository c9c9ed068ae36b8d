#!/usr/bin/env bash
# The GPU check of the trainer (speed, kill-and-resume, evaluation): fits in 8 minutes on one H100,
# writes everything under $OUT.
#
#   1. the speed table for the paper's setting (ResNet50, 256 x 512, batch 8, all four losses):
#      fp32 / bf16 eager from in-memory batches, bf16 from the carried cache with the default
#      workers (does the loader keep up?), then bf16 + torch.compile;
#   2. a 300-step training run from the carried cache, twice uninterrupted and once SIGKILLed
#      halfway and resumed (deterministic algorithms on), with the losses compared step by step;
#   3. `semidepth evaluate` of the trained network on held-out frames.
#
# Before: make the data on the CPU machine (the GPU machine has no open3d) and carry it:
#   python bench/gpu/gpu_check_data.py                      # -> data/gpu_check (about 45 MiB)
#   then copy the working tree with data/gpu_check to the GPU machine and run there, within 9 minutes:
#   bash bench/gpu/gpu_check.sh
# Afterwards put $OUT/speed.md (it names the card) into bench/results/train_speed.md.
#
# Environment: OUT (default ./gpu_check_out), DATA (default data/gpu_check), PYTHON (python3),
# DEVICE (cuda; `DEVICE=cpu STEPS=12 ...` rehearses the script on a CPU machine at a small size),
# STEPS (300), ENCODER (resnet50), HEIGHT/WIDTH (256/512), BATCH (8), SPEED_STEPS (20),
# RUNS (the training runs' folder; default a temporary one, removed at the end).
set -u
cd "$(dirname "$0")/../.."
REPO=$(pwd)
OUT=${OUT:-$REPO/gpu_check_out}
DATA=${DATA:-$REPO/data/gpu_check}
PYTHON=${PYTHON:-python3}
DEVICE=${DEVICE:-cuda}
STEPS=${STEPS:-300}
ENCODER=${ENCODER:-resnet50}
HEIGHT=${HEIGHT:-256}
WIDTH=${WIDTH:-512}
BATCH=${BATCH:-8}
SPEED_STEPS=${SPEED_STEPS:-20}
export PYTHONPATH=$REPO${PYTHONPATH:+:$PYTHONPATH}
mkdir -p "$OUT"
SUMMARY=$OUT/summary.md
START=$(date +%s)
elapsed() { echo $(( $(date +%s) - START )); }
note() { echo "$*" | tee -a "$SUMMARY"; }

note "# GPU check ($(date -u +%FT%TZ))"
{
  echo '```'
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>&1 || echo "no nvidia-smi"
  "$PYTHON" -c "import torch, sys; print('python', sys.version.split()[0], 'torch', torch.__version__, 'cuda', torch.version.cuda, 'available', torch.cuda.is_available()); print('device', torch.cuda.get_device_name(0) if torch.cuda.is_available() else 'cpu', 'bf16', torch.cuda.is_available() and torch.cuda.is_bf16_supported()); print('cpus', len(__import__('os').sched_getaffinity(0)))"
  echo '```'
} 2>&1 | tee -a "$SUMMARY"
if [ ! -f "$DATA/train.h5" ]; then
  note "error: $DATA/train.h5 missing: run python bench/gpu/gpu_check_data.py here and carry data/gpu_check"
  exit 2
fi
TRAIN=("$PYTHON" -m semidepth.cli train --cache "$DATA/train.h5" --encoder "$ENCODER" --height "$HEIGHT"
       --width "$WIDTH" --batch-size "$BATCH" --device "$DEVICE" --quiet)
SPEED=("$PYTHON" bench/train_speed.py --device "$DEVICE" --encoder "$ENCODER" --height "$HEIGHT" --width "$WIDTH"
       --batch-size "$BATCH" --steps "$SPEED_STEPS" --warmup 5)

# 1a. eager speed table (about a minute)
note ""; note "## 1. Speed, the paper's setting ($ENCODER, ${HEIGHT}x${WIDTH}, batch $BATCH)"
timeout 150 "${SPEED[@]}" --precision fp32 bf16 --compile off --source memory --json "$OUT/speed_eager.json" \
  > "$OUT/speed_eager.txt" 2>&1; note "eager table: exit $? at $(elapsed) s"
timeout 90 "${SPEED[@]}" --precision auto --compile off --source cache --cache "$DATA/train.h5" --workers auto \
  --json "$OUT/speed_cache.json" > "$OUT/speed_cache.txt" 2>&1; note "from the cache: exit $? at $(elapsed) s"

# 2. 300 steps: twice uninterrupted, once killed halfway (SIGKILL) and resumed
note ""; note "## 2. $STEPS steps from the carried cache, SIGKILL halfway, resume"
EVERY=$(( STEPS / 6 )); [ "$EVERY" -lt 1 ] && EVERY=1
HALF=$(( STEPS / 2 + EVERY / 2 ))
# The runs' checkpoints (ResNet50 + Adam: ~0.7 GB each) stay out of $OUT; their logs are copied there.
# RUNS, when not given: a private temporary folder, removed when the script ends.
if [ -z "${RUNS:-}" ]; then RUNS=$(mktemp -d); trap 'rm -rf "$RUNS"' EXIT; fi
rm -rf "$RUNS"; mkdir -p "$RUNS"
for name in a b; do
  timeout 120 "${TRAIN[@]}" --out "$RUNS/$name" --max-steps "$STEPS" --checkpoint-every "$EVERY" --deterministic \
    > "$RUNS/$name.log" 2>&1; note "uninterrupted run $name: exit $? at $(elapsed) s"
done
setsid "${TRAIN[@]}" --out "$RUNS/killed" --max-steps "$STEPS" --checkpoint-every "$EVERY" --deterministic \
  > "$RUNS/killed.log" 2>&1 &
PID=$!
for _ in $(seq 1 1200); do
  n=$(cat "$RUNS/killed/metrics.jsonl" 2>/dev/null | wc -l)
  [ "$n" -ge "$HALF" ] && break
  kill -0 "$PID" 2>/dev/null || break
  sleep 0.1
done
kill -9 -- -"$PID" 2>/dev/null; wait "$PID" 2>/dev/null
note "killed at step $(wc -l < "$RUNS/killed/metrics.jsonl" 2>/dev/null || echo '?') (checkpoint every $EVERY) at $(elapsed) s"
timeout 120 "$PYTHON" -m semidepth.cli train --resume "$RUNS/killed" --quiet > "$RUNS/resumed.log" 2>&1
note "resumed: exit $? ($(head -c 200 "$RUNS/resumed.log" | tr '\n' ' ')) at $(elapsed) s"
"$PYTHON" - "$RUNS" "$STEPS" "$OUT" <<'EOF' 2>&1 | tee -a "$SUMMARY"
import json, sys
from pathlib import Path
from semidepth.train.loop import read_metrics
runs, steps, out = Path(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
r = {k: read_metrics(runs / k / "metrics.jsonl") for k in ("a", "b", "killed")}
for k, v in r.items():
    print(f"- run {k}: {len(v)} records, steps {[x['step'] for x in v][:1]}..{[x['step'] for x in v][-1:]}")
terms = ("total", "reconstruction", "left_right", "supervised", "smoothness")
def diff(x, y):
    worst, equal = 0.0, 0
    for p, q in zip(x, y):
        assert p["step"] == q["step"]
        d = max(abs(p[t] - q[t]) / max(abs(p[t]), 1e-12) for t in terms if t in p)
        worst, equal = max(worst, d), equal + (d == 0)
    return worst, equal
ok = all(len(v) == steps for v in r.values()) and [x["step"] for x in r["killed"]] == list(range(1, steps + 1))
w_ab, e_ab = diff(r["a"], r["b"])
w_ak, e_ak = diff(r["a"], r["killed"])
print(f"- every step logged once in all three runs: {ok}")
print(f"- uninterrupted a vs b (run-to-run nondeterminism): max relative loss difference {w_ab:.3g}, bit-equal steps {e_ab}/{steps}")
print(f"- uninterrupted a vs killed+resumed: max relative loss difference {w_ak:.3g}, bit-equal steps {e_ak}/{steps}")
last = {k: v[-1]["total"] for k, v in r.items() if v}
print(f"- final total loss: {last}; first: {r['a'][0]['total'] if r['a'] else None}")
json.dump({"complete": ok, "a_vs_b": [w_ab, e_ab], "a_vs_killed": [w_ak, e_ak], "final": last},
          open(out / "resume.json", "w"), indent=1)
EOF
for name in a b killed; do
  mkdir -p "$OUT/runs/$name"
  cp "$RUNS/$name/metrics.jsonl" "$RUNS/$name/config.json" "$OUT/runs/$name/" 2>/dev/null
done
cp "$RUNS"/*.log "$OUT/runs/" 2>/dev/null

# 3. evaluate the trained network on the held-out frames
note ""; note "## 3. semidepth evaluate (held-out frames)"
timeout 90 "$PYTHON" -m semidepth.cli evaluate --checkpoint "$RUNS/a/depth_net.pt" --raw "$DATA/eval/raw" \
  --annotated "$DATA/eval/annotated" --split "$DATA/eval/split.txt" --device "$DEVICE" --out "$OUT/evaluate.json" --quiet \
  > "$OUT/evaluate.txt" 2>&1; note "evaluate: exit $? at $(elapsed) s"
{ echo '```'; cat "$OUT/evaluate.txt"; echo '```'; } >> "$SUMMARY"

# 1b. compiled (its compile time counts; last, so that a slow compile cannot crowd out the rest)
note ""; note "## 1b. bf16 + torch.compile"
timeout 200 "${SPEED[@]}" --precision bf16 --compile on --source memory --json "$OUT/speed_compiled.json" \
  > "$OUT/speed_compiled.txt" 2>&1; note "compiled table: exit $? at $(elapsed) s"

"$PYTHON" - "$OUT" <<'EOF' 2>&1 | tee "$OUT/speed.md" >> "$SUMMARY"
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
rows = []
for name in ("speed_eager", "speed_cache", "speed_compiled"):
    f = out / f"{name}.json"
    rows += json.loads(f.read_text()) if f.is_file() else []
import torch
card = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "CPU"
print(f"Measured on {card}, torch {torch.__version__} (bench/gpu/gpu_check.sh)\n")
print("| precision | compile | source | workers | samples/s | step ms | data | prep | forward | loss | backward | optimiser | warm-up excess s |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    ms = lambda k: f"{1000 * r[k]:.1f}"
    print(f"| {r['precision']} | {r['compile']} | {r['source']} | {'auto' if r['workers'] is None else r['workers']} | "
          f"{r['samples_per_s']:.1f} | {ms('step')} | {ms('data')} | {ms('prep')} | {ms('forward')} | {ms('loss')} | "
          f"{ms('backward')} | {ms('optimizer')} | {r['warmup_excess']:.1f} |")
if rows:
    best = max(rows, key=lambda r: r["samples_per_s"])
    print(f"\nBest: {best['samples_per_s']:.1f} samples/s ({best['precision']}, compile {best['compile']}, {best['source']}); "
          f"the paper's 547,000 stereo samples would take {547_000 / best['samples_per_s'] / 60:.0f} min.")
EOF
note ""; note "total: $(elapsed) s"
