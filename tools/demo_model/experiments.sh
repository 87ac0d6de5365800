#!/usr/bin/env bash
# The paper's experiments on the synthetic world with the bundled model (README, "The
# paper's experiments"): `ragdrive eval` on fresh held-out sets of both domains with
# retrieval (hybrid key), without retrieval, and with the video-only key. The memory holds
# suburb clips only, so city-night is zero-shot out of distribution, as Spoken-SAX is in
# the paper. Usage (from the repository root, after `cargo build --release`):
#   bash tools/demo_model/experiments.sh [WORKDIR]      # CLIPS=40 by default
set -euo pipefail
REPO=$(cd "$(dirname "$0")/../.." && pwd)
WORK=${1:-/tmp/ragdrive-experiments}
RAGDRIVE=${RAGDRIVE:-$REPO/target/release/ragdrive}
CLIPS=${CLIPS:-40}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
mkdir -p "$WORK"
cd "$REPO"
for domain in suburb city-night; do
  seed=$([ $domain = suburb ] && echo 9101 || echo 9102)
  [ -f "$WORK/test-$domain/manifest.jsonl" ] || "$RAGDRIVE" data synth --out "$WORK/test-$domain" --clips $CLIPS --domain $domain --seed $seed --size 64
  for setting in hybrid none video; do
    case $setting in
      hybrid) flags=(--k 2 --key hybrid) ;;
      none) flags=(--no-retrieval) ;;
      video) flags=(--k 2 --key video) ;;
    esac
    "$RAGDRIVE" eval --memory assets/memory --data "$WORK/test-$domain/manifest.jsonl" --out "$WORK/$domain-$setting" "${flags[@]}" \
      > "$WORK/$domain-$setting.txt"
  done
done
# One table row per (domain, setting): caption metrics x100, control RMSE and A1.0.
python3 - "$WORK" <<'PY'
import json, sys, os
work = sys.argv[1]
print("| domain | retrieval | action B4 | action M | action C | justif. B4 | justif. M | justif. C | speed RMSE | speed A1.0 | course RMSE | course A1.0 |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for domain in ["suburb", "city-night"]:
    for setting, label in [("hybrid", "hybrid (RAG-Driver)"), ("none", "none"), ("video", "video-only key")]:
        m = json.load(open(os.path.join(work, f"{domain}-{setting}", "metrics.json")))
        def cap(name):
            c = m[name]
            met = c.get("METEOR")
            return [f"{c['Bleu_4']*100:.1f}", f"{met*100:.1f}" if isinstance(met, (int, float)) else "n/a", f"{c['CIDEr']*100:.1f}"]
        s = m["control_signal"]
        r = lambda v: "n/a" if v is None else f"{v:.2f}"
        row = [domain, label] + cap("action") + cap("justification") + [r(s["speed_RMSE"]), f"{s['speed_A1.0']*100:.1f}", r(s["course_RMSE"]), f"{s['course_A1.0']*100:.1f}"]
        print("| " + " | ".join(row) + " |")
PY
