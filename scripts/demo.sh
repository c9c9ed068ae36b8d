#!/usr/bin/env bash
# Set up (if needed) and run the main job on the synthetic default.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
cd "$ROOT"
OUT="${1:-$ROOT/runs/demo}"
"$ROOT/.venv/bin/python" -m pipelines demo --out "$OUT" "${@:2}"
