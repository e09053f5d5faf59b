#!/usr/bin/env bash
# The GPU figures of bench/README.md in one go, on the lent single-GPU machine (see the device notes in
# bench/README.md for how the wheels get there). Writes logs and JSON under $OUT.
#   bash bench/gpu_figures.sh tracking|packing [MINUTES]
set -uo pipefail
out=${OUT:-out}; mkdir -p "$out"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$out/card.txt"
case "$1" in
  tracking)
    python3 bench/tracking.py throughput --envs 4096 --steps 300 --json "$out/throughput_4096.json" 2>&1 | tee "$out/throughput.log"
    python3 bench/tracking.py throughput --envs 1024 --steps 300 --json "$out/throughput_1024.json" 2>&1 | tee -a "$out/throughput.log"
    python3 bench/tracking.py train --motions 10 --envs-per-motion 1024 --minutes "${2:-6}" \
      --json "$out/train.json" 2>&1 | tee "$out/train.log" ;;
  packing)
    python3 bench/packing.py --actors 1 2 4 --motions-per-actor 2 --envs 1024 --iterations "${2:-40}" 2>&1 \
      | grep -v "Module \|Kernel cache\|^\s*$" | tee "$out/packing.log" ;;
esac
