#!/usr/bin/env bash
# Writes the H.264 video fixtures under fixtures/data/video/h264/ (run by hand, never by
# tests; needs ffmpeg with libx264 and python3 with numpy).
#
#   tools/fixtures_video/generate.sh
#
# Three clips of ffmpeg's moving `testsrc2` pattern, 30 frames at 15 fps (2 s):
#   baseline.mov    Constrained Baseline, 100x60 (coded 112x64: exercises SPS cropping),
#                   `moov` before `mdat` (the others have `mdat` first)
#   high.mp4        High, no B-frames (-bf 0), 96x64
#   high_bframes.mp4 High with B-frames (x264 defaults), 96x64
#   high_bt709_full.mp4 High, no B-frames, 96x64, VUI: BT.709 matrix, full range, a sync
#                   sample every 6 frames (decoding a segment starts at the one before it)
# and beside each, in CLIP.expected/, the frames ffmpeg itself decodes and converts
# (`ffmpeg -i CLIP %05d.png`, its default swscale yuv420p -> rgb24 conversion) at the
# indices ragdrive samples (docs/video.md): 8 frames at linspace(0, n - 1, 8) over the
# whole clip, and 8 over the segment [SEG_START, SEG_END] seconds, listed in
# CLIP.expected/indices.json. Only the PNGs of those indices are kept.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/../.." && pwd)
OUT="$ROOT/fixtures/data/video/h264"
FRAMES=30
FPS=15
SEG_START=0.5
SEG_END=1.7
mkdir -p "$OUT"
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

encode() { # name size x264-options...
  local name=$1 size=$2
  shift 2
  ffmpeg -y -loglevel error -f lavfi -i "testsrc2=size=$size:rate=$FPS" -frames:v $FRAMES \
    -c:v libx264 -pix_fmt yuv420p "$@" "$OUT/$name"
}

encode baseline.mov 100x60 -profile:v baseline -movflags +faststart
encode high.mp4 96x64 -profile:v high -bf 0
encode high_bframes.mp4 96x64 -profile:v high -bf 3
encode high_bt709_full.mp4 96x64 -profile:v high -bf 0 -g 6 -keyint_min 6 -sc_threshold 0 -colorspace bt709 -color_primaries bt709 -color_trc bt709 \
  -color_range pc

for clip in baseline.mov high.mp4 high_bframes.mp4 high_bt709_full.mp4; do
  dir="$OUT/$clip.expected"
  rm -rf "$dir" "$TMP/all"
  mkdir -p "$dir" "$TMP/all"
  ffmpeg -loglevel error -i "$OUT/$clip" "$TMP/all/%05d.png"
  python3 - "$TMP/all" "$dir" "$FRAMES" "$FPS" "$SEG_START" "$SEG_END" <<'PY'
import json, math, pathlib, shutil, sys
import numpy as np

src, dst = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
frames, fps, start, end = int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6])
decoded = sorted(src.glob("*.png"))
assert len(decoded) == frames, f"ffmpeg decoded {len(decoded)} frames, expected {frames}"
# LanguageBind's decord backend: np.linspace(0, n - 1, 8, dtype=int) over the file.
whole = np.linspace(0, frames - 1, 8, dtype=int).tolist()
# pytorchvideo's decord get_clip: range(ceil(fps * start), min(ceil(fps * end), n)), then
# UniformTemporalSubsample: linspace over those frames, truncated.
first, stop = math.ceil(fps * start), min(math.ceil(fps * end), frames)
segment = [first + int(i) for i in np.linspace(0, stop - first - 1, 8, dtype=int)]
for i in sorted(set(whole + segment)):
    shutil.copy(decoded[i], dst / f"{i:05d}.png")
json.dump({"frames": frames, "fps": fps, "whole": whole,
           "segment": {"start": start, "end": end, "indices": segment}},
          open(dst / "indices.json", "w"), indent=1)
PY
done
for clip in baseline.mov high.mp4 high_bframes.mp4 high_bt709_full.mp4; do
  ffprobe -v error -select_streams v:0 -show_entries stream=profile,has_b_frames,width,height,nb_frames \
    -of compact "$OUT/$clip"
done
du -sh "$OUT"
