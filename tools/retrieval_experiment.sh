#!/usr/bin/env bash
# The retrieval experiment: on synthetic clips (`data synth`, domain suburb), the
# fraction of each clip's top-k neighbours (leave-one-out over the memory) whose `kind`
# equals its own, for
#   - the untrained retriever (seeded initial weights: `retriever train --epochs 0`),
#   - the trained retriever (same seed, so it starts from exactly those weights),
#   - the video-only key (cosine over the pooled video embeddings: the paper's
#     visual-only ablation),
#   - and, for context, the 28 signal values alone (cosine, computed here in Python).
#
# Usage: tools/retrieval_experiment.sh [WORKDIR]
# Environment (defaults in brackets):
#   MODEL   model or tower directory            [fixtures/languagebind/video-tower]
#   SIZE    frame size; default: the tower's image_size from its config.json
#   CLIPS   clips [300]    SEED  synth seed [1]    KS  values of k ["2 10 32"]
#   DIMS    retriever widths [256,128]   EPOCHS [10]   BATCH [128]   TRAIN_SEED [0]
#   RAGDRIVE  the binary [${CARGO_TARGET_DIR:-target}/release/ragdrive, built if missing]
# Prints one table row per k; everything it made stays in WORKDIR.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
work="${1:-$(mktemp -d /tmp/ragdrive-retrieval-XXXXXX)}"
MODEL="${MODEL:-$root/fixtures/languagebind/video-tower}"
CLIPS="${CLIPS:-300}"
SEED="${SEED:-1}"
KS="${KS:-2 10 32}"
DIMS="${DIMS:-256,128}"
EPOCHS="${EPOCHS:-10}"
BATCH="${BATCH:-128}"
TRAIN_SEED="${TRAIN_SEED:-0}"
BIN="${RAGDRIVE:-${CARGO_TARGET_DIR:-$root/target}/release/ragdrive}"
if [ ! -x "$BIN" ]; then
  (cd "$root" && cargo build --release --quiet)
fi
if [ -z "${SIZE:-}" ]; then
  SIZE="$(python3 -c '
import json, os, sys
d = sys.argv[1]
# an original Video-LLaVA directory keeps its tower config in the mm_video_tower directory
top = json.load(open(os.path.join(d, "config.json")))
if isinstance(top.get("mm_video_tower"), str) and os.path.isfile(os.path.join(d, top["mm_video_tower"], "config.json")):
    top = json.load(open(os.path.join(d, top["mm_video_tower"], "config.json")))
v = top.get("vision_config", top)
print(v.get("image_size", 224))' "$MODEL")"
fi
mkdir -p "$work"
cd "$work"
log="$work/log.txt"
: > "$log"
step() { echo "+ $*" >> "$log"; "$@" >> "$log" 2>&1; }

rm -rf data mem-untrained mem-trained r-untrained r-trained
step "$BIN" data synth --out data --clips "$CLIPS" --domain suburb --seed "$SEED" --size "$SIZE"
step "$BIN" retriever train --data data/manifest.jsonl --model "$MODEL" --epochs 0 --dims "$DIMS" \
  --seed "$TRAIN_SEED" --quiet --out r-untrained
step "$BIN" memory build --model "$MODEL" --retriever r-untrained --data data/manifest.jsonl --out mem-untrained
step "$BIN" retriever train --memory mem-untrained --epochs "$EPOCHS" --batch "$BATCH" --dims "$DIMS" \
  --seed "$TRAIN_SEED" --quiet --out r-trained
cp -r mem-untrained mem-trained
step "$BIN" memory reembed --memory mem-trained --retriever r-trained

fraction() { # MEMORY KEY K
  "$BIN" memory neighbours --memory "$1" --key "$2" -k "$3" --data data/manifest.jsonl --json 2>>"$log" |
    python3 -c 'import json, sys; print("%.4f" % json.load(sys.stdin)["fraction"])'
}
signals_fraction() { # K: cosine over the 28 key values, leave-one-out, ties to the lower index
  python3 - "$1" <<'EOF'
import json, math, sys
k = int(sys.argv[1])
rows = [json.loads(l) for l in open("data/manifest.jsonl") if l.strip()]
keys = [sum((r["signals"][s][:7] for s in ("speed", "curvature", "acceleration", "course")), []) for r in rows]
units = []
for v in keys:
    n = math.sqrt(sum(x * x for x in v)) or 1.0
    units.append([x / n for x in v])
same = total = 0
for i, q in enumerate(units):
    scored = sorted(((-sum(a * b for a, b in zip(q, u)), j) for j, u in enumerate(units) if j != i))[:k]
    same += sum(rows[j]["kind"] == rows[i]["kind"] for _, j in scored)
    total += len(scored)
print("%.4f" % (same / total))
EOF
}

echo "model $MODEL, $CLIPS suburb clips (seed $SEED, ${SIZE}px), retriever dims $DIMS, $EPOCHS epochs (seed $TRAIN_SEED)"
echo "same-kind fraction of the top-k neighbours, leave-one-out over the memory"
printf "%4s  %16s  %14s  %10s  %12s\n" k "untrained hybrid" "trained hybrid" "video-only" "signals-only"
for k in $KS; do
  printf "%4s  %16s  %14s  %10s  %12s\n" "$k" \
    "$(fraction mem-untrained hybrid "$k")" \
    "$(fraction mem-trained hybrid "$k")" \
    "$(fraction mem-untrained video "$k")" \
    "$(signals_fraction "$k")"
done
grep -E "train loss|held-out" "$log" | tail -1 || true
echo "(commands and their output: $log; per-kind figures: $BIN memory neighbours --memory $work/mem-trained --data $work/data/manifest.jsonl)"
