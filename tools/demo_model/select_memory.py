"""Pick the training clips that the demo's memory database will hold.

The memory stores each entry's frames raw (8 x 64 x 64 x 3 = 98,304 bytes), so it holds a
balanced subset of the training clips, not all of them: PER_KIND clips of each of the 8
behaviour kinds, drawn with a fixed seed, in manifest order. The lines are copied
verbatim from the synth manifest, so the frame paths are relative to the synth output
directory ($BUILD/train): the file is valid there (build_assets.sh writes it there and
copies it to assets/memory-train.jsonl).
"""

import argparse
import json
import random
from collections import defaultdict
from pathlib import Path

SEED = 20261213
PER_KIND = 15  # 8 kinds x 15 = 120 entries = 11.8 MB of raw frames


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args()
    lines = [l for l in args.train.read_text().splitlines() if l.strip()]
    by_kind = defaultdict(list)
    for i, line in enumerate(lines):
        by_kind[json.loads(line)["kind"]].append(i)
    rng = random.Random(SEED)
    chosen = sorted(i for kind in sorted(by_kind) for i in rng.sample(by_kind[kind], PER_KIND))
    args.out.write_text("".join(lines[i] + "\n" for i in chosen))
    print(f"{len(chosen)} of {len(lines)} training clips -> {args.out} ({len(chosen) * 8 * 64 * 64 * 3} bytes of raw frames)")


if __name__ == "__main__":
    main()
