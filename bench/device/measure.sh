#!/usr/bin/env bash
# On the GPU machine (~9 min, one call): the device tests on CUDA, bench/studies/gpu_measure.py (both backends, every
# device operator set: per generation at B = 2 and 1000, 10,000 generations end to end, 20-seed quality,
# the fitness kernel against the copy bandwidth) and the GA benchmarks as pytest-benchmark JSON.
# Writes log.txt, device_ga.json/.md and bench-ga-cuda.json into $OUT. docs/harness.md, "On the GPU machine".
set -u
LOG=log.txt
. bench/device/prepare.sh
el pytest --device cuda
timeout 120 python3 -P -m pytest -q -p no:cacheprovider --device cuda tests/test_backend_parity.py tests/test_backend_device.py \
  tests/test_ga_backends.py tests/test_kernel_rates.py tests/test_ga_device.py 2>&1 | tail -40 >> "$L"
el gpu_measure
PYTHONPATH=/tmp/site:/tmp/src timeout 310 python3 bench/studies/gpu_measure.py --out "$OUT" --budget 290 >> "$L" 2>&1
el bench-ga
timeout 80 python3 -P -m pytest -q -p no:cacheprovider bench/suites/test_bench_ga.py -k "not full_run and not numpy" --benchmark-only \
  --device cuda --benchmark-min-rounds=3 --benchmark-max-time=0.5 --benchmark-json "$OUT/bench-ga-cuda.json" 2>&1 | tail -25 >> "$L"
el done
grep -E "passed|failed|ms/gen|loop|Mbit|FAILED|slot-evals|===|rror" "$L" | head -80
