#!/usr/bin/env bash
# Measure the current localizer on each layout with the same hyper-parameters (no per-layout
# tuning): generate the small preset, train with the defaults, bench on the held-out runs and the
# held-out shopper sessions. Usage: worker/sim/measure_layouts.sh OUT_ROOT [LAYOUT ...]
# (default layouts: egocart crosswise lshape; PRESET=demo for the 320x240 demo preset, default
# small). Results: OUT_ROOT/<layout>/bench.json.
set -euo pipefail
root=${1:?OUT_ROOT}
shift || true
layouts=("$@")
[ ${#layouts[@]} -eq 0 ] && layouts=(egocart crosswise lshape)
py="${PYTHON:-.venv/bin/python}"
preset="${PRESET:-small}"
for lay in "${layouts[@]}"; do
  d="$root/$lay"
  slug=$([ "$lay" = egocart ] && echo demo || echo "demo-$lay")
  nice -n 10 "$py" -m backend.cli demo-store generate --out "$d" --preset "$preset" --seed 7 \
    --layout "$lay" --no-mapping-videos --if-stale
  if [ ! -d "$d/model" ]; then
    nice -n 10 "$py" -m backend.cli train --store "$slug" --data "$d" --out "$d/model.tmp" --no-register
    mv "$d/model.tmp" "$d/model"
  fi
  nice -n 10 "$py" -m backend.cli bench localization --data "$d" --model "$d/model" \
    --conditions nominal --sessions 5 --json "$d/bench.json"
done
