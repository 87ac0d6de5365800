"""Writes the tiny MP4 fixtures under fixtures/data/video/ (run by hand, never by tests).

    /opt/refenv/bin/python tools/data/gen_video_fixtures.py

Needs `pip install imageio-ffmpeg` (a static ffmpeg binary on PyPI); ffmpeg is not a
runtime dependency of ragdrive. Both clips are 64x48, 10 frames at 10 fps (1 s) of
ffmpeg's `testsrc` pattern: one H.264 (avc1), one MPEG-4 Part 2 (mp4v).
"""
import pathlib
import subprocess

import imageio_ffmpeg

OUT = pathlib.Path(__file__).resolve().parents[2] / "fixtures" / "data" / "video"


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    ffmpeg = imageio_ffmpeg.get_ffmpeg_exe()
    source = ["-f", "lavfi", "-i", "testsrc=size=64x48:rate=10:duration=1"]
    for name, codec in [("tiny_h264.mp4", ["-c:v", "libx264", "-pix_fmt", "yuv420p"]),
                        ("tiny_mpeg4.mp4", ["-c:v", "mpeg4"])]:
        subprocess.run([ffmpeg, "-y", "-loglevel", "error", *source, *codec,
                        "-frames:v", "10", str(OUT / name)], check=True)
        print(OUT / name, (OUT / name).stat().st_size, "bytes")


if __name__ == "__main__":
    main()
