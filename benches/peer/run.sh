#!/usr/bin/env bash
# ragdrive beside llama.cpp (the Vulkan build of benches/peer/build.sh) on the same
# random weights (benches/peer/make_models.py) and the same adapter: pp and tg per (model,
# format), one markdown table on stdout (docs/benchmarks.md). Not run in CI.
#
#   benches/peer/run.sh [--shapes tiny,7b-2l] [--formats f16,q8_0,q4_0] [-p 512] [-n 32] [--reps 3]
#                       [--results DIR] [--peer-no-warmup]
#
# --peer-no-warmup passes --no-warmup to the Vulkan llama-bench, whose warm-up is a whole
# extra pp run (an 8-layer 7B pp512 takes 16-36 minutes there on lavapipe; its tg warm-up is
# one token); ragdrive's and the CPU column's warm-ups stay. Its first run then includes
# shader compilation (seconds).
# --results keeps every engine's JSON in DIR (default: a temporary directory, removed at the
# end); the table is printed from everything DIR holds, so runs of several shapes with
# different --reps, one after the other, end in one table.
#
# Environment: RAGDRIVE_PEER_DIR (build.sh's directory, default /work/scratch-bench/peer),
# RAGDRIVE_MODELS (generated models, default /work/scratch-bench/models), RAGDRIVE_BIN
# (default target/release/ragdrive, built when absent). Missing models are generated and
# quantized first. A format ragdrive does not offer shows as n/a in its column.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
peer=${RAGDRIVE_PEER_DIR:-/work/scratch-bench/peer}
models=${RAGDRIVE_MODELS:-/work/scratch-bench/models}
ragdrive=${RAGDRIVE_BIN:-$root/target/release/ragdrive}
shapes=tiny,7b-2l formats=f16,q8_0,q4_0 p=512 n=32 reps=3 results= peer_args=()
while [ $# -gt 0 ]; do
    case $1 in
        --shapes) shapes=$2; shift 2 ;;
        --formats) formats=$2; shift 2 ;;
        -p) p=$2; shift 2 ;;
        -n) n=$2; shift 2 ;;
        --reps) reps=$2; shift 2 ;;
        --results) results=$2; shift 2 ;;
        --peer-no-warmup) peer_args=(--no-warmup); shift ;;
        *) echo "run.sh: unknown argument $1 (see the header of $0)" >&2; exit 2 ;;
    esac
done

bench=$peer/build-vulkan/bin/llama-bench
quantize=$peer/build-vulkan/bin/llama-quantize
for tool in "$bench" "$quantize"; do
    [ -x "$tool" ] || { echo "run.sh: $tool is missing: run benches/peer/build.sh first" >&2; exit 1; }
done
if [ ! -x "$ragdrive" ]; then
    (cd "$root" && cargo build --release) >&2
fi

if [ -z "$results" ]; then
    results=$(mktemp -d)
    trap 'rm -rf "$results"' EXIT
else
    mkdir -p "$results"
fi
adapter=$("$ragdrive" adapters --json | python3 -c 'import json, sys; print(json.load(sys.stdin)[0]["name"])')

for shape in ${shapes//,/ }; do
    dir=$models/$shape
    [ -f "$dir/f16.gguf" ] || python3 "$here/make_models.py" --out "$models" --shapes "$shape" >&2
    for format in ${formats//,/ }; do
        # --pure: every matrix in the format, as ragdrive stores it (by default llama-quantize
        # keeps q4_0's output.weight in Q6_K, 11% more bytes per token at 7b-2l).
        gguf=$dir/$format.gguf
        [ "$format" = f16 ] || gguf=$dir/$format-pure.gguf
        if [ ! -f "$gguf" ]; then
            "$quantize" --pure "$dir/f16.gguf" "$gguf.tmp" "${format^^}" > "$results/quantize.log" 2>&1 ||
                { cat "$results/quantize.log" >&2; exit 1; }
            mv "$gguf.tmp" "$gguf"
        fi
        tag=$shape.$format
        echo "== $shape $format: ragdrive" >&2
        if ! RAGDRIVE_ADAPTER=0 "$ragdrive" bench --model "$dir/hf" --weights "$format" -p "$p" -n "$n" --reps "$reps" \
            --json > "$results/$tag.ragdrive.json" 2> "$results/$tag.ragdrive.err"; then
            echo "ragdrive failed on $shape $format: $(tail -n 3 "$results/$tag.ragdrive.err")" >&2
            rm -f "$results/$tag.ragdrive.json"
        fi
        echo "== $shape $format: llama.cpp Vulkan (device 0)" >&2
        # Vulkan device 0 whatever its type: ggml skips CPU-type devices such as lavapipe by default.
        GGML_VK_VISIBLE_DEVICES=0 "$bench" -m "$gguf" -p "$p" -n "$n" -r "$reps" -ngl 99 ${peer_args[@]+"${peer_args[@]}"} -o json \
            > "$results/$tag.vulkan.json"
        echo "== $shape $format: llama.cpp CPU" >&2
        # No Vulkan device visible: the same binary runs on its CPU backend alone.
        GGML_VK_VISIBLE_DEVICES= "$bench" -m "$gguf" -p "$p" -n "$n" -r "$reps" -ngl 0 -o json \
            > "$results/$tag.cpu.json"
    done
done
python3 "$here/table.py" --adapter "$adapter" "$results"
