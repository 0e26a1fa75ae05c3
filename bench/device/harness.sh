#!/usr/bin/env bash
# On the GPU machine (~9 min, one call, after measure.sh on the same warm machine or on its own): the harness's
# gpu-table on CUDA and on the same host's CPU (today's defaults, then the paper's modes), and the sweep
# executors on 16 cores (36 NLP cases of `figures`: serial, --jobs 16, --cluster local:16; each run's wall
# time is in its results file's runs table). Writes log2.txt and the results files into $OUT.
set -u
LOG=log2.txt
. bench/device/prepare.sh
el gpu-table defaults
timeout 170 python3 -P -m skycache bench gpu-table --backend warp --device cuda,cpu --results "$OUT/gpu-table.sqlite" --quiet >> "$L" 2>&1
el gpu-table paper modes
timeout 120 python3 -P -m skycache bench gpu-table --backend warp --device cuda,cpu --bcd-acceptance paper --bcd-starts initial \
  --ga-operators paper --results "$OUT/gpu-table.sqlite" --quiet >> "$L" 2>&1
SEL="figures --algorithm nlp --figure fig_schemes_vs_PWPT --figure fig_schemes_vs_S --max-points 6 --no-warm-start --quiet"
el executors: serial
timeout 150 python3 -P -m skycache bench $SEL --results "$OUT/exec-serial.sqlite" >> "$L" 2>&1
el executors: --jobs 16
timeout 60 python3 -P -m skycache bench $SEL --jobs 16 --results "$OUT/exec-jobs16.sqlite" >> "$L" 2>&1
el executors: --cluster local:16
timeout 70 python3 -P -m skycache bench $SEL --cluster local:16 --results "$OUT/exec-cluster16.sqlite" >> "$L" 2>&1
el done
grep -E "===|rror" "$L" | tail -40
