"""Tiny LanguageBind video tower fixture: random checkpoint + reference activations.

Runs LanguageBind's own model code (pip package `languagebind` 0.1.0, i.e. the
PKU-YuanGroup/LanguageBind `languagebind/video/modeling_video.py` with shims for newer
transformers) on CPU. See README.md beside this file for the forward semantics and the
one command that regenerates `fixtures/languagebind/video-tower/`.
"""

import argparse
import importlib.util
import json
import os
import platform
import sys
import types
from importlib import metadata
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from spec_forward import video_tower as spec_video_tower

SEED = 20240601
NUM_FRAMES = 8

VISION_CONFIG = {
    "hidden_size": 32,
    "intermediate_size": 64,
    "num_hidden_layers": 3,
    "num_attention_heads": 4,
    "num_channels": 3,
    "image_size": 28,
    "patch_size": 14,
    "hidden_act": "gelu",
    "layer_norm_eps": 1e-5,
    "attention_dropout": 0.0,
    "projection_dim": 16,
    "add_time_attn": True,
    "num_frames": NUM_FRAMES,
    "force_patch_dropout": 0.0,
    # 0 = plain temporal_attn Linear layers, as in LanguageBind_Video_merge (LoRA merged).
    "lora_r": 0,
}

# Only the vision tower is exported; the text tower exists because LanguageBindVideo
# (the class the real checkpoint is loaded with) always builds one.
TEXT_CONFIG = {
    "hidden_size": 16,
    "intermediate_size": 32,
    "num_hidden_layers": 1,
    "num_attention_heads": 2,
    "vocab_size": 64,
    "max_position_embeddings": 8,
    "hidden_act": "gelu",
}


def import_languagebind_video():
    """Imports `languagebind.video.*` without running the package's `__init__`.

    The package root imports every modality's processor, and those need torchvision
    (absent here: no torchvision build matches this torch). The modeling code itself
    needs only torch, transformers, einops and peft.
    """
    spec = importlib.util.find_spec("languagebind")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("languagebind is not installed: run tools/fixtures_vision/setup_env.sh")
    stub = types.ModuleType("languagebind")
    stub.__path__ = list(spec.submodule_search_locations)
    sys.modules["languagebind"] = stub
    from languagebind.video.configuration_video import LanguageBindVideoConfig
    from languagebind.video.modeling_video import LanguageBindVideo

    return LanguageBindVideoConfig, LanguageBindVideo


def randomise(module: nn.Module, gen: torch.Generator) -> None:
    """Overwrites every parameter of `module` with seeded random values.

    LayerNorm weights are 1 + N(0, 0.2), LayerNorm and Linear biases N(0, 0.1), Linear and
    conv weights N(0, 1/fan_in), the class, position and temporal embeddings N(0, 0.5),
    so that a wrong or missing term anywhere changes the outputs.
    """
    done = set()

    def fill(param, std, mean=0.0):
        with torch.no_grad():
            param.copy_(torch.randn(param.shape, generator=gen, dtype=param.dtype) * std + mean)
        done.add(id(param))

    for sub in module.modules():
        if isinstance(sub, nn.LayerNorm):
            fill(sub.weight, 0.2, 1.0)
            fill(sub.bias, 0.1)
        elif isinstance(sub, (nn.Linear, nn.Conv2d)):
            fan_in = sub.weight[0].numel()
            fill(sub.weight, fan_in**-0.5)
            if sub.bias is not None:
                fill(sub.bias, 0.1)
        elif isinstance(sub, nn.Embedding):
            fill(sub.weight, 0.5)
    for name, param in module.named_parameters():
        if id(param) not in done and name.split(".")[-1] in ("class_embedding", "temporal_embedding"):
            fill(param, 0.5)
    missed = [name for name, param in module.named_parameters() if id(param) not in done]
    if missed:
        raise RuntimeError(f"parameters left at their init values: {missed}")


def run_tower(vision_model, frames: torch.Tensor, clips: int):
    """Calls the tower the way Video-LLaVA's LanguageBindVideoTower does.

    `frames` is [clips * T, C, H, W], clip-major. The tower gets [clips, C, T, H, W]
    (the processor's layout), so it pools over the T frames of each clip.
    """
    video = frames.reshape(clips, NUM_FRAMES, *frames.shape[1:]).permute(0, 2, 1, 3, 4)
    out = vision_model(pixel_values=video, output_hidden_states=True, return_dict=True)
    per_frame = vision_model.post_layernorm(out.last_hidden_state[:, 0, :])
    return {
        "hidden_layer_m2": out.hidden_states[-2],
        "last_hidden": out.last_hidden_state,
        "pooled": out.pooler_output,
        "pooled_per_frame": per_frame,
        "n_hidden_states": len(out.hidden_states),
    }


def versions() -> dict:
    names = ["torch", "transformers", "languagebind", "einops", "peft", "safetensors", "numpy"]
    found = {name: metadata.version(name) for name in names}
    found["python"] = platform.python_version()
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    repo = Path(__file__).resolve().parents[2]
    parser.add_argument("--out", type=Path, default=repo / "fixtures/languagebind/video-tower")
    args = parser.parse_args()
    LanguageBindVideoConfig, LanguageBindVideo = import_languagebind_video()

    torch.manual_seed(SEED)
    gen = torch.Generator().manual_seed(SEED)
    config = LanguageBindVideoConfig(
        text_config=TEXT_CONFIG, vision_config=VISION_CONFIG, projection_dim=VISION_CONFIG["projection_dim"]
    )
    model = LanguageBindVideo(config).eval()
    randomise(model.vision_model, gen)
    randomise(model.visual_projection, gen)

    side = VISION_CONFIG["image_size"]
    frames1 = torch.randn((NUM_FRAMES, 3, side, side), generator=gen)
    # Two clips, the first being frames1: its outputs must equal the single-clip ones.
    frames2 = torch.cat([frames1, torch.randn((NUM_FRAMES, 3, side, side), generator=gen)])

    args.out.mkdir(parents=True, exist_ok=True)
    weights = {
        name: tensor.detach().contiguous()
        for name, tensor in model.state_dict().items()
        if (name.startswith("vision_model.") and not name.endswith("position_ids"))
        or name == "visual_projection.weight"
    }
    save_file(weights, str(args.out / "model.safetensors"), metadata={"format": "pt"})
    config.save_pretrained(str(args.out))

    # Reference values in float64 from the f32 weights; f32 runs give the error scale.
    with torch.no_grad():
        ref64 = model.double()
        r1 = run_tower(ref64.vision_model, frames1.double(), 1)
        r2 = run_tower(ref64.vision_model, frames2.double(), 2)
        proj1 = ref64.visual_projection(r1["pooled"])
        spec_hidden, spec_pooled = spec_video_tower(
            {k: v.double() for k, v in weights.items()}, VISION_CONFIG, frames2.double(), NUM_FRAMES
        )
        model.float()
        f1 = run_tower(model.vision_model, frames1, 1)
        reloaded = LanguageBindVideo.from_pretrained(str(args.out)).eval()
        re1 = run_tower(reloaded.vision_model, frames1, 1)

    hidden = VISION_CONFIG["hidden_size"]
    tokens = (side // VISION_CONFIG["patch_size"]) ** 2 + 1
    assert r1["n_hidden_states"] == VISION_CONFIG["num_hidden_layers"] + 1
    assert r1["hidden_layer_m2"].shape == (NUM_FRAMES, tokens, hidden)
    reference = {
        "pixel_values": frames1,
        "hidden_layer_m2": r1["hidden_layer_m2"],
        "last_hidden": r1["last_hidden"],
        "pooled": r1["pooled"].reshape(hidden),
        "pooled_per_frame": r1["pooled_per_frame"],
        "projected": proj1.reshape(-1),
        "batch2.pixel_values": frames2,
        "batch2.hidden_layer_m2": r2["hidden_layer_m2"],
        "batch2.last_hidden": r2["last_hidden"],
        "batch2.pooled": r2["pooled"],
    }
    reference = {name: t.float().contiguous() for name, t in reference.items()}
    save_file(reference, str(args.out / "reference.safetensors"))

    def max_diff(a, b):
        return float((a.double() - b.double()).abs().max())

    checks = {
        "f32_vs_f64_max_abs": {k: max_diff(f1[k], r1[k]) for k in ("hidden_layer_m2", "last_hidden", "pooled")},
        "reloaded_f32_vs_f32_max_abs": {k: max_diff(re1[k], f1[k]) for k in ("hidden_layer_m2", "last_hidden")},
        "batch2_clip0_vs_single_clip_max_abs": max_diff(r2["last_hidden"][:NUM_FRAMES], r1["last_hidden"]),
        "spec_forward_vs_languagebind_f64_max_abs": {
            "hidden_layer_m2": max_diff(spec_hidden[-2], r2["hidden_layer_m2"]),
            "last_hidden": max_diff(spec_hidden[-1], r2["last_hidden"]),
            "pooled": max_diff(spec_pooled, r2["pooled"]),
        },
        "max_abs_value": {k: float(r1[k].abs().max()) for k in ("hidden_layer_m2", "last_hidden", "pooled")},
    }
    if checks["reloaded_f32_vs_f32_max_abs"]["last_hidden"] > 0:
        raise RuntimeError(f"reloading the saved checkpoint changed the outputs: {checks}")
    if max(checks["spec_forward_vs_languagebind_f64_max_abs"].values()) > 1e-10:
        raise RuntimeError(f"spec_forward.py disagrees with LanguageBind's code: {checks}")
    if checks["batch2_clip0_vs_single_clip_max_abs"] > 1e-10:
        raise RuntimeError(f"clips of one batch are not independent: {checks}")
    info = {
        "generator": "tools/fixtures_vision/generate_video_tower.py",
        "seed": SEED,
        "versions": versions(),
        "config_layout": "LanguageBindVideoConfig (LanguageBind_Video_merge layout): read vision_config",
        "weights": "model.safetensors: vision_model.* and visual_projection.weight, f32; "
        "no text_model.*, no position_ids buffer",
        "computed_in": "float64 from the f32 weights, stored as f32",
        "reference_tensors": {name: list(t.shape) for name, t in reference.items()},
        "checks": checks,
    }
    (args.out / "reference.json").write_text(json.dumps(info, indent=2) + "\n")
    print(json.dumps(checks, indent=2))


if __name__ == "__main__":
    main()
