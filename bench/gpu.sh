#!/usr/bin/env bash
# One call on a lent CUDA machine: install, run the CUDA-capable tests and the throughput
# benchmark on cuda, write everything under $OUT. The GPU machine reaches no package index, so
# wheels must be carried: `pip download -d wheels warp-lang numpy mujoco usd-core rerun-sdk pytest`
# here, then run this with carry=["wheels"] (keep under the carry limit; drop rerun-sdk/usd-core
# wheels if needed, they are not used by these tests).
set -euo pipefail
OUT=${OUT:-$(mktemp -d)}
VENV=$(mktemp -d)/venv
python3 -m venv "$VENV"
PIP="$VENV/bin/python -m pip"
if [ -d wheels ]; then
  $PIP install --quiet --no-index --find-links wheels warp-lang numpy mujoco pytest
  $PIP install --quiet --no-index --find-links wheels --no-deps -e .
else
  $PIP install --quiet -e ".[test]"
fi
nvidia-smi > "$OUT/nvidia-smi.txt" 2>&1 || true
# Tests that take the `device` fixture run on cuda:0 too; the rest stay on the CPU.
"$VENV/bin/python" -m pytest -q tests/test_verification.py tests/test_contacts.py -k "verification or device" 2>&1 | tee "$OUT/tests.txt" || true
"$VENV/bin/python" bench/throughput.py --device cuda --worlds 1024 4096 16384 --steps 200 \
  --json "$OUT/throughput.jsonl" 2>&1 | tee "$OUT/throughput.txt"
"$VENV/bin/python" bench/throughput.py --scene scenes/box_pile.xml --device cuda --worlds 1024 4096 16384 \
  --steps 200 --json "$OUT/throughput.jsonl" 2>&1 | tee "$OUT/throughput_box_pile.txt"
