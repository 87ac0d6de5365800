#!/usr/bin/env bash
# Regenerates everything under assets/ for `ragdrive demo` from fixed seeds:
#   assets/clips/{suburb,city-night}/   held-out clips (manifest.jsonl + frames)
#   assets/model/                       the trained tiny RAG-Driver (original Video-LLaVA layout, f16)
#   assets/memory-train.jsonl           the training clips the demo memory holds
#   assets/retriever/, assets/memory/   the retriever (`ragdrive retriever train`) and memory (`ragdrive memory build`)
#   assets/demo.json                    the held-out clip sets `ragdrive demo` runs, with their synth seeds
# Rendered training data, checkpoints and logs go to $BUILD (default /tmp/demo-build), never
# into the repository. Usage (from the repository root):
#   bash tools/demo_model/build_assets.sh            # all stages
#   STAGES="verify" bash tools/demo_model/build_assets.sh
set -euo pipefail

REPO=$(cd "$(dirname "$0")/../.." && pwd)
BUILD=${BUILD:-/tmp/demo-build}
RAGDRIVE=${RAGDRIVE:-$REPO/target/release/ragdrive}   # `cargo build --release` first
PY=${PY:-/opt/lbenv/bin/python}                # tools/fixtures_vision/setup_env.sh builds it
STAGES=${STAGES:-"data train memory verify retrieval"}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}

SIZE=64            # = the tower's image_size: the engine's scale + centre crop is then the identity
TRAIN_CLIPS=800
TRAIN_SEED=101
HELDOUT_CLIPS=8
HELDOUT_SEED_SUBURB=9001
HELDOUT_SEED_CITY=9002
EPOCHS=6
LR=2e-3
TRAIN_MINUTES=33
RETRIEVER_DIMS=256,128
RETRIEVER_EPOCHS=20   # time budget: the schedule is step-bound unless the shared machine is slower (see train.py)

cd "$REPO"
mkdir -p "$BUILD"
for stage in $STAGES; do
  case $stage in
    data)
      rm -rf "$BUILD/train" assets/clips/suburb assets/clips/city-night
      "$RAGDRIVE" data synth --out "$BUILD/train" --clips $TRAIN_CLIPS --domain suburb --seed $TRAIN_SEED --size $SIZE
      "$RAGDRIVE" data synth --out assets/clips/suburb --clips $HELDOUT_CLIPS --domain suburb --seed $HELDOUT_SEED_SUBURB --size $SIZE
      "$RAGDRIVE" data synth --out assets/clips/city-night --clips $HELDOUT_CLIPS --domain city-night --seed $HELDOUT_SEED_CITY --size $SIZE
      ;;
    train)
      rm -rf assets/model
      nice -n 10 "$PY" tools/demo_model/train.py --train "$BUILD/train/manifest.jsonl" --out assets/model \
        --work "$BUILD" --epochs $EPOCHS --lr $LR --max-minutes $TRAIN_MINUTES --threads 2 2>&1 | tee "$BUILD/train.log"
      ;;
    memory)
      "$PY" tools/demo_model/select_memory.py --train "$BUILD/train/manifest.jsonl" --out "$BUILD/train/memory-train.jsonl"
      cp "$BUILD/train/memory-train.jsonl" assets/memory-train.jsonl
      ;;
    verify)
      # Rust tokenizer probe: tokprobe.rs linked against the engine's own `tokenizers` build
      # (default-features off + fancy-regex) from a `cargo build --release` deps folder.
      DEPS=${DEPS:-$REPO/target/release/deps}
      if [ ! -x "$BUILD/tokprobe" ]; then
        for T in "$DEPS"/libtokenizers-*.rlib; do for J in "$DEPS"/libserde_json-*.rlib; do
          [ -e "$T" ] && [ -e "$J" ] || continue
          rustc --edition 2021 -O tools/demo_model/tokprobe.rs -o "$BUILD/tokprobe" -L dependency="$DEPS" \
            --extern tokenizers="$T" --extern serde_json="$J" 2>/dev/null && break 2
        done; done
        [ -x "$BUILD/tokprobe" ] || echo "note: no tokenizers build in $DEPS; Rust tokenizer check skipped (set DEPS)" >&2
      fi
      nice -n 10 "$PY" tools/demo_model/verify.py --model assets/model --ragdrive "$RAGDRIVE" --work "$BUILD" \
        --train "$BUILD/train/manifest.jsonl" --memory "$BUILD/train/memory-train.jsonl" \
        --clips assets/clips/suburb/manifest.jsonl assets/clips/city-night/manifest.jsonl --tokprobe "$BUILD/tokprobe" 2>&1 | tee "$BUILD/verify.log"
      mkdir -p tools/demo_model/results
      cp "$BUILD/verify.json" "$BUILD/train_summary.json" tools/demo_model/results/
      ;;
    retrieval)
      # The retriever, trained with the engine on the whole training set (its inputs: the
      # demo tower's pooled video embedding ++ the 28 signal values), then the memory of the
      # selected clips embedded with it, and the demo's clip sets.
      rm -rf assets/retriever assets/memory
      "$RAGDRIVE" retriever train --data "$BUILD/train/manifest.jsonl" --model assets/model --out assets/retriever \
        --dims $RETRIEVER_DIMS --epochs $RETRIEVER_EPOCHS --seed 0 --weights f32
      "$RAGDRIVE" memory build --model assets/model --retriever assets/retriever \
        --data "$BUILD/train/memory-train.jsonl" --out assets/memory --weights f32
      cat > assets/demo.json <<JSON
{
  "domains": [
    {"name": "suburb", "description": "held out, the training domain (sunny suburb, right-hand traffic)",
     "manifest": "clips/suburb/manifest.jsonl",
     "synth": {"domain": "suburb", "clips": $HELDOUT_CLIPS, "seed": $HELDOUT_SEED_SUBURB, "size": $SIZE}},
    {"name": "city-night", "description": "unseen domain, zero-shot (rainy night city, left-hand traffic); the memory holds suburb clips only",
     "manifest": "clips/city-night/manifest.jsonl",
     "synth": {"domain": "city-night", "clips": $HELDOUT_CLIPS, "seed": $HELDOUT_SEED_CITY, "size": $SIZE}}
  ]
}
JSON
      ;;
    *) echo "unknown stage $stage" >&2; exit 2 ;;
  esac
done
du -sb assets/model assets/clips assets/memory-train.jsonl 2>/dev/null || true
