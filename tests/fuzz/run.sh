#!/bin/sh
# Build the link fuzzer (clang libFuzzer + ASan/UBSan) and run it for SECONDS (default 60) on
# its corpus: the seeds of tests/fuzz/seeds.py (every message cut short, then the e-stop the
# harness checks) and what earlier runs found. Every input is checked for the properties in
# fuzz_link.c (outputs off outside HOMING/ARMED; an e-stop after the input is obeyed).
# Usage: tests/fuzz/run.sh [SECONDS]    Needs build/mavlink (make protocol), clang and python3.
set -eu
seconds="${1:-60}"
root="$(cd "$(dirname "$0")/../.." && pwd)"
out="$root/build/fuzz"
mkdir -p "$out/corpus"
python3 "$root/tests/fuzz/seeds.py" "$out/seeds"
cc="${CLANG:-clang}"
command -v "$cc" >/dev/null || { echo "fuzz: clang not found (apt-get install clang)" >&2; exit 1; }
[ -f "$root/build/mavlink/c/tdcr/mavlink.h" ] || { echo "fuzz: run 'make protocol' first" >&2; exit 1; }
# -fno-sanitize=alignment: the generated MAVLink headers read packed fields unaligned by design.
"$cc" -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize=alignment \
    -fno-sanitize-recover=undefined -DPIO_UNIT_TESTING -DTDCR_ENABLE_TEST_COMMANDS \
    -I"$root/firmware" -isystem "$root/build/mavlink/c" \
    "$root"/firmware/core/*.c "$root/firmware/ports/native/hal_native.c" \
    "$root/tests/fuzz/fuzz_link.c" -lm -o "$out/fuzz_link"
cd "$out"
exec ./fuzz_link -max_total_time="$seconds" -max_len=4096 -print_final_stats=1 corpus seeds
