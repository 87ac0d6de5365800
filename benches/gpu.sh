#!/usr/bin/env bash
# ragdrive on a GPU machine (Vulkan, Metal or DX12 through wgpu): builds the release binary
# and runs the `ragdrive bench` set, then prints one markdown table with the card's name and
# writes it to a file (docs/benchmarks.md). Meant to fit 8 minutes with the build.
#
#   benches/gpu.sh [--allow-cpu] [--small] [--out FILE] [--reps N]
#
# The set: Vicuna-7B (32 layers) pp512 / tg32 with f16, q8_0 and q4_0 weights (a format the
# build does not offer is listed as such), the LanguageBind ViT-L/14 tower on one clip of 8
# frames at 224 px, top-2 over 100k x 1024 embeddings, and a 7B RA-ICL query (3 videos x
# 512 rows + 700 text tokens in one prefill, 3 answers of 20 tokens); where the card has
# shader-f16, also f16 pp / tg with the weights read as f16 (RAGDRIVE_F16=native) beside the
# default unpack2x16float; and f16 pp / tg with the weights in the storage the policy does not
# pick on this adapter (textures on GPUs, buffers on CPU adapters: RAGDRIVE_WEIGHT_STORAGE);
# then the matrix-vector kernels alone in every weight storage and input binding
# (`cargo bench --bench engine -- matvec`, not with --small), listed under the table.
# It refuses to run on a CPU or software adapter (lavapipe, SwiftShader) unless --allow-cpu.
# --small (or RAGDRIVE_GPU_SH_SMALL=1) runs the same set on the tiny demo shape with short
# tests, to check the script itself on such an adapter. RAGDRIVE_ADAPTER picks the adapter.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
allow_cpu=0 small=${RAGDRIVE_GPU_SH_SMALL:-0} out="" reps=3
while [ $# -gt 0 ]; do
    case $1 in
        --allow-cpu) allow_cpu=1; shift ;;
        --small) small=1; shift ;;
        --out) out=$2; shift 2 ;;
        --reps) reps=$2; shift 2 ;;
        *) echo "gpu.sh: unknown argument $1 (see the header of $0)" >&2; exit 2 ;;
    esac
done

start=$(date +%s)
echo "== building ragdrive (release)" >&2
(cd "$root" && cargo build --release --bin ragdrive) >&2
ragdrive=$root/target/release/ragdrive
built=$(( $(date +%s) - start ))

if [ "$small" = 1 ]; then
    model=(--shape tiny) tests=(-p 64 -n 8) topk=2000
else
    model=(--shape 7b) tests=(-p 512 -n 32) topk=100000
fi
results=$(mktemp -d)
trap 'rm -rf "$results"' EXIT

# The adapter ragdrive picks, from a run too short to cost anything.
"$ragdrive" bench --shape tiny -p 1 -n 1 --reps 1 --json > "$results/probe.json"
read -r device_type shader_f16 storage adapter < <(python3 -c '
import json, sys
r = json.load(open(sys.argv[1]))
print(r["device_type"], int(r["shader_f16"]), r["weight_storage"], r["adapter"])' "$results/probe.json")
if [ "$device_type" = Cpu ] || [[ "${adapter,,}" =~ llvmpipe|swiftshader|softpipe ]]; then
    if [ "$allow_cpu" != 1 ]; then
        echo "gpu.sh: the adapter found is a CPU/software one ($adapter, $device_type): no GPU is visible." >&2
        echo "        Check the driver (\`ragdrive adapters\`), pick one with RAGDRIVE_ADAPTER, or pass --allow-cpu." >&2
        exit 1
    fi
    echo "gpu.sh: running on a CPU adapter ($adapter) as --allow-cpu asks" >&2
fi

# f16 once more with the weights in the other storage, and where the device has shader-f16
# read as f16 (RAGDRIVE_F16=native, from buffers) beside the default unpack2x16float: the
# A/Bs that decide the policy's defaults for this kind of card (docs/kernels.md).
other=texture
[ "$storage" = texture ] && other=buffer
runs="f16 f16-$other q8_0 q4_0"
[ "$shader_f16" = 1 ] && runs="f16 f16-$other f16-native q8_0 q4_0"
for run in $runs; do
    format=${run%%-*} extra=() vars=()
    [ "$run" = f16 ] && extra=(--tower --topk "$topk" --ra-icl)
    [ "$run" = f16-native ] && vars=(RAGDRIVE_F16=native RAGDRIVE_WEIGHT_STORAGE=buffer)
    [ "$run" = "f16-$other" ] && vars=(RAGDRIVE_WEIGHT_STORAGE=$other)
    echo "== ${vars[*]} ${model[*]} $format ${tests[*]} ${extra[*]}" >&2
    if ! env "${vars[@]}" "$ragdrive" bench "${model[@]}" --weights "$format" "${tests[@]}" --reps "$reps" "${extra[@]}" \
        --json > "$results/$run.json" 2> "$results/$run.err"; then
        echo "gpu.sh: $run: $(grep -m1 -i error "$results/$run.err" || tail -n 1 "$results/$run.err")" >&2
        rm -f "$results/$run.json"
    fi
done

# The matrix-vector kernels alone, every weight storage x input x reduction (and f16 load)
# alternating in one process: the decode A/B behind the policy's storage and input defaults,
# in seconds on a GPU (cargo bench builds the engine benchmarks once more).
# --small skips it (it times 7B shapes: minutes on lavapipe).
if [ "$small" != 1 ]; then
    echo "== cargo bench --bench engine -- matvec" >&2
    if ! (cd "$root" && cargo bench --bench engine -- matvec) > "$results/matvec.txt" 2> "$results/matvec.err"; then
        echo "gpu.sh: matvec: $(tail -n 1 "$results/matvec.err")" >&2
    fi
fi
total=$(( $(date +%s) - start ))

table=$(python3 - "$results" "$built" "$total" "$runs" <<'PY'
import json, sys
from pathlib import Path
d, built, total, names = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4].split()
runs = {f: json.loads((d / f"{f}.json").read_text()) for f in names if (d / f"{f}.json").exists()}
if not runs:
    sys.exit("gpu.sh: every run failed")
first = next(iter(runs.values()))
g = lambda x: f"{x:.3g}"  # three significant digits: tiny shapes give small figures
lim = first["limits"]
print(f"## {first['adapter']} ({first['backend']}, {first['device_type']}), driver {first['driver']}\n")
print(f"model {first['model']}; buffer copy {g(lim['copy_gb_per_s'])} GB/s, FMA peak {g(lim['fma_gflops'])} GFLOPS; "
      f"build {built} s, whole script {total} s\n")
print("| test | weights | rate | effective | fraction of limit | load |")
print("| --- | --- | --- | --- | --- | --- |")
for f in names:
    r = runs.get(f)
    if r is None:
        print(f"| pp / tg | {f} | failed or not available in this build (gpu.sh's stderr says which) | | | |")
        continue
    f = f"{r['weights']} in {r['weight_storage']}s"
    if r["weights"] == "f16":
        f += f", {r['f16_loads'].lower()} loads"
    rss, frac = r["load_peak_rss_bytes"], r["load_rss_fraction_of_limit"]
    load = f"{r['load_s']:.1f} s, peak RSS {rss / 2**30:.2f} GiB ({frac:.2f} of the limit)" if rss else f"{r['load_s']:.1f} s"
    print(f"| pp{r['pp_tokens']} | {f} | {r['pp_tokens_per_s']:.1f} ± {r['pp_stddev']:.1f} tokens/s | "
          f"{g(r['pp_matmul_gflops'])} GFLOPS | {g(r['pp_fraction_of_fma_peak'])} of FMA | {load} |")
    print(f"| tg{r['tg_tokens']} | {f} | {r['tg_tokens_per_s']:.2f} ± {r['tg_stddev']:.2f} tokens/s | "
          f"{g(r['tg_weight_gb_per_s'])} GB/s of weights | {g(r['tg_fraction_of_copy_bandwidth'])} of copy, "
          f"{g(r['tg_fraction_of_weight_reads'])} of the {g(r['limits']['weight_read_gb_per_s'])} GB/s "
          f"weight-read peak ({r['weight_storage']}) | |")
r = runs.get("f16")
if r:
    t, k, q = r["tower"], r["topk"], r["ra_icl"]
    print(f"| tower {t['layers']} x {t['width']}, {t['frames']} frames of {t['image_size']} px | f16 | "
          f"{t['clips_per_s']['median']:.2f} clips/s | | | |")
    print(f"| top-{k['k']} of {k['rows']} x {k['dim']} | {k['format']} | {k['queries_per_s']['median']:.1f} queries/s | "
          f"{g(k['gb_per_s'])} GB/s | {g(k['gb_per_s'] / lim['copy_gb_per_s'])} of copy | |")
    s = q["shape"]
    print(f"| RA-ICL {s['videos']} x {s['rows_per_video']} rows + {s['text_tokens']} tokens, {s['turns']} answers "
          f"of {s['answer_tokens']} | f16 | {q['total_s']:.2f} s (prefill {q['prefill_s']:.2f} s, answers "
          f"{q['answers_s']:.2f} s) | {g(q['prefill_tokens_per_s'])} tokens/s prefill | | |")
PY
)
if [ -s "$results/matvec.txt" ]; then
    table+=$'\n\n'"Matrix-vector products (\`cargo bench --bench engine -- matvec\`, GB/s of weights):"$'\n\n```\n'
    table+=$(grep -E '^(## matvec|1x)' "$results/matvec.txt")$'\n```'
fi
echo "$table"
if [ -z "$out" ]; then
    slug=$(echo "$adapter" | tr -cs 'A-Za-z0-9' '-' | sed 's/-*$//')
    out=gpu-bench-$slug-$(date -u +%Y%m%d-%H%M).md
fi
echo "$table" > "$out"
echo "gpu.sh: table written to $out ($total s in all)" >&2
[ "$total" -le 480 ] || echo "gpu.sh: warning: took $total s, more than the 8 minutes it is meant to fit" >&2
