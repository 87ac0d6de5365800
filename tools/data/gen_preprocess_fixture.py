"""Writes the frame-preprocessing reference fixture under fixtures/data/preprocess/.

    /opt/refenv/bin/python tools/data/gen_preprocess_fixture.py

Run by hand, never by tests. Needs `pip install --no-deps pytorchvideo` in /opt/refenv
(its `transforms/functional.py` is loaded directly, because the package `__init__` wants
torchvision).

1. Renders real-looking driving frames with PIL (sky gradient, road, lane marks, cars,
   a sign, a patch of sensor noise), moving a little from frame to frame, as PNGs:
   road_640x360 (10 frames), highway_1280x720 (2 frames), portrait_300x500 (3 frames).
2. Runs LanguageBind's video transform on them (decord path of
   `LanguageBind/video/processing_video.py`): frames picked with
   `np.linspace(0, n - 1, T, dtype=int)`, uint8 [T,H,W,C] -> [C,T,H,W], `/ 255`,
   `NormalizeVideo(mean, std)`, pytorchvideo `ShortSideScale(S)` (the real
   `short_side_scale`: bilinear `interpolate`, `align_corners=False`),
   `CenterCropVideo(S)` (torchvision `_functional_video.center_crop`:
   `int(round((h - S) / 2.0))`), no flip; then [T,C,S,S] as Video-LLaVA passes it.
3. Saves to reference.safetensors (float32):
   - `{clip}.default.subset`: T=8, S=224, CLIP mean/std, pixels [:, :, 3::7, 3::7]
     -> [8, 3, 32, 32];
   - `{clip}.default.mean`: the same output's mean over H, W -> [8, 3];
   - `{clip}.small.full`: T=4, S=64, mean 0.5, std 0.25, the whole output [4, 3, 64, 64].
"""
import importlib.util
import pathlib

import numpy as np
import torch
from PIL import Image, ImageDraw
from safetensors.torch import save_file

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "fixtures" / "data" / "preprocess"

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
CONFIGS = {
    "default": dict(frames=8, size=224, mean=CLIP_MEAN, std=CLIP_STD),
    "small": dict(frames=4, size=64, mean=(0.5, 0.5, 0.5), std=(0.25, 0.25, 0.25)),
}
CLIPS = {"road_640x360": (640, 360, 10), "highway_1280x720": (1280, 720, 2), "portrait_300x500": (300, 500, 3)}


def load_short_side_scale():
    import pytorchvideo

    path = pathlib.Path(pytorchvideo.__file__).parent / "transforms" / "functional.py"
    spec = importlib.util.spec_from_file_location("ptv_functional", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.short_side_scale


def render_frame(width, height, t, rng):
    img = Image.new("RGB", (width, height))
    px = img.load()
    horizon = int(height * 0.45)
    draw = ImageDraw.Draw(img)
    for y in range(horizon):  # sky gradient
        k = y / max(horizon - 1, 1)
        draw.line([(0, y), (width, y)], fill=(int(70 + 110 * k), int(130 + 80 * k), int(230 - 30 * k)))
    draw.rectangle([0, horizon, width, height], fill=(88, 112, 64))  # grass
    cx = width // 2 + 3 * t
    draw.polygon([(cx - width // 16, horizon), (cx + width // 16, horizon), (width, height), (0, height)],
                 fill=(72, 72, 76))  # road
    for k in range(6):  # dashed centre line, moving towards the camera
        y0 = horizon + (k * (height - horizon)) // 6 + (7 * t) % 12
        y1 = y0 + (height - horizon) // 14
        draw.line([(cx, y0), (cx + (y1 - horizon) // 40, y1)], fill=(235, 230, 210), width=max(1, width // 200))
    car_w = width // 7
    x0 = width // 3 - 2 * t
    draw.rounded_rectangle([x0, int(height * 0.55), x0 + car_w, int(height * 0.55) + car_w // 2],
                           radius=car_w // 10, fill=(180, 24, 30))  # a red car
    draw.ellipse([width - width // 5, height // 5, width - width // 8, height // 5 + width // 14],
                 fill=(200, 30, 30), outline=(250, 250, 250), width=2)  # a sign
    noise = rng.integers(-40, 40, size=(height // 6, width // 6, 3))  # sensor noise patch
    ny, nx = height // 2, width // 12
    arr = np.asarray(img).astype(np.int16)
    arr[ny:ny + noise.shape[0], nx:nx + noise.shape[1]] += noise
    return Image.fromarray(np.clip(arr, 0, 255).astype(np.uint8))


def reference(frames_uint8, cfg, short_side_scale):
    n = frames_uint8.shape[0]
    ids = np.linspace(0, n - 1, cfg["frames"], dtype=int)
    video = torch.from_numpy(frames_uint8[ids]).permute(3, 0, 1, 2).float()  # C,T,H,W
    video = video / 255.0
    mean = torch.tensor(cfg["mean"], dtype=torch.float32)[:, None, None, None]
    std = torch.tensor(cfg["std"], dtype=torch.float32)[:, None, None, None]
    video = (video - mean) / std
    video = short_side_scale(video, cfg["size"])
    h, w = video.shape[-2:]
    s = cfg["size"]
    i, j = int(round((h - s) / 2.0)), int(round((w - s) / 2.0))
    video = video[..., i:i + s, j:j + s]
    return video.permute(1, 0, 2, 3).contiguous()  # T,C,S,S


def main():
    short_side_scale = load_short_side_scale()
    rng = np.random.default_rng(7)
    tensors = {}
    for name, (width, height, count) in CLIPS.items():
        clip_dir = OUT / name
        clip_dir.mkdir(parents=True, exist_ok=True)
        for old in clip_dir.glob("*.png"):
            old.unlink()
        frames = []
        for t in range(count):
            frame = render_frame(width, height, t, rng)
            frame.save(clip_dir / f"frame_{t:03d}.png", optimize=True)
            # Read back as the pipeline would (PNG is lossless).
            frames.append(np.asarray(Image.open(clip_dir / f"frame_{t:03d}.png").convert("RGB")))
        frames = np.stack(frames)
        default = reference(frames, CONFIGS["default"], short_side_scale)
        tensors[f"{name}.default.subset"] = default[:, :, 3::7, 3::7].contiguous()
        tensors[f"{name}.default.mean"] = default.mean(dim=(2, 3)).contiguous()
        tensors[f"{name}.small.full"] = reference(frames, CONFIGS["small"], short_side_scale)
    save_file(tensors, str(OUT / "reference.safetensors"))
    total = sum(p.stat().st_size for p in OUT.rglob("*") if p.is_file())
    print(f"wrote {OUT} ({total} bytes)")


if __name__ == "__main__":
    main()
