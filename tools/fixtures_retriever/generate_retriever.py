"""Tiny retriever fixtures: random weights, embed reference, two Adam steps of triplet loss.

Writes fixtures/retriever/tiny/ and fixtures/retriever/ln-off/ (see README.md beside this
file). Reference values are computed in float64 from the f32 weights and stored as f32.
"""

import argparse
import json
import platform
from importlib import metadata
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file
from torch import nn

from retriever import Retriever, RetrieverConfig

SEED = 5052
SERIES_LEN = 7
N_EMBED = 37
N_TRIPLETS = 8
MARGIN = 1.0
DISTANCE_EPS = 1e-6  # torch.pairwise_distance: ||x1 - x2 + eps||_2
ADAM = {"lr": 1e-3, "betas": (0.9, 0.999), "eps": 1e-8, "weight_decay": 0.0}

TINY = RetrieverConfig(video_dim=16, signal_dim=28, dims=[24, 20, 12], layer_norm=True)
LN_OFF = RetrieverConfig(video_dim=16, signal_dim=28, dims=[24, 20, 12], layer_norm=False)


def signals(rng: np.random.Generator, n: int) -> np.ndarray:
    """[n, 28] control signals shaped like BDD-X ones, rounded to 2 decimals as in the
    prompt text they are parsed from: speed (m/s, 0..20), curvature, acceleration
    (gradient of speed), course (deg per step, first 0, within +-10)."""
    base = rng.uniform(0.0, 20.0, size=(n, 1))
    speed = np.clip(base + np.cumsum(rng.normal(0.0, 0.6, size=(n, SERIES_LEN)), axis=1), 0.0, 20.0)
    curvature = rng.uniform(-0.5, 0.5, size=(n, SERIES_LEN))
    acceleration = np.gradient(speed, axis=1)
    course = rng.uniform(-10.0, 10.0, size=(n, SERIES_LEN))
    course[:, 0] = 0.0
    return np.round(np.concatenate([speed, curvature, acceleration, course], axis=1), 2)


def key_rows(rng: np.random.Generator, n: int, video_dim: int) -> torch.Tensor:
    """[n, video_dim + 28]: a pooled-video-like N(0, 1) part, then the signals."""
    video = rng.normal(0.0, 1.0, size=(n, video_dim))
    return torch.from_numpy(np.concatenate([video, signals(rng, n)], axis=1)).float()


def randomise(model: nn.Module, gen: torch.Generator) -> None:
    """LayerNorm weight 1 + N(0, 0.2), bias N(0, 0.1); Linear weight N(0, 1/fan_in), bias N(0, 0.1)."""
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, nn.LayerNorm):
                module.weight.copy_(1.0 + 0.2 * torch.randn(module.weight.shape, generator=gen))
                module.bias.copy_(0.1 * torch.randn(module.bias.shape, generator=gen))
            elif isinstance(module, nn.Linear):
                module.weight.copy_(torch.randn(module.weight.shape, generator=gen) * module.in_features**-0.5)
                module.bias.copy_(0.1 * torch.randn(module.bias.shape, generator=gen))


def triplet_loss_spec(a, p, n):
    """What nn.TripletMarginLoss(margin=1, p=2) computes: mean_i max(d(a,p) - d(a,n) + margin, 0)."""

    def dist(x, y):
        return torch.sqrt(((x - y + DISTANCE_EPS) ** 2).sum(dim=-1))

    return torch.clamp(dist(a, p) - dist(a, n) + MARGIN, min=0.0).mean()


def adam_spec(param, grad, m, v, step):
    """torch.optim.Adam (no weight decay, amsgrad off), step counted from 1."""
    beta1, beta2 = ADAM["betas"]
    m = beta1 * m + (1 - beta1) * grad
    v = beta2 * v + (1 - beta2) * grad * grad
    denom = torch.sqrt(v) / np.sqrt(1 - beta2**step) + ADAM["eps"]
    return param - (ADAM["lr"] / (1 - beta1**step)) * m / denom, m, v


def save_model(model: Retriever, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "retriever.json").write_text(json.dumps(model.config.to_json_dict(), indent=2) + "\n")
    weights = {name: t.detach().float().contiguous() for name, t in model.state_dict().items()}
    save_file(weights, str(out / "retriever.safetensors"))


def training_reference(model: Retriever, batch: dict, normalize_before_loss: bool) -> tuple:
    """Two Adam steps on the same triplet batch; returns (tensors, summary)."""
    model = model.double()
    embed = model if normalize_before_loss else model.project
    optimizer = torch.optim.Adam(model.parameters(), **ADAM)
    loss_fn = nn.TripletMarginLoss(margin=MARGIN, p=2)
    names = [name for name, _ in model.named_parameters()]
    spec = {name: (p.detach().clone(), torch.zeros_like(p), torch.zeros_like(p)) for name, p in model.named_parameters()}
    tensors, summary = {}, {"normalize_before_loss": normalize_before_loss}
    for step, (loss_key, grad_prefix, updated_prefix) in enumerate(
        [("loss", "grad.", "updated."), ("loss2", "grad2.", "updated2.")], start=1
    ):
        optimizer.zero_grad()
        a, p, n = (embed(batch[k].double()) for k in ("anchor", "positive", "negative"))
        loss = loss_fn(a, p, n)
        if abs(loss.item() - triplet_loss_spec(a, p, n).item()) > 1e-12:
            raise RuntimeError("triplet_loss_spec disagrees with nn.TripletMarginLoss")
        loss.backward()
        optimizer.step()
        with torch.no_grad():
            hinge = (torch.norm(a - p + DISTANCE_EPS, dim=-1) - torch.norm(a - n + DISTANCE_EPS, dim=-1) + MARGIN)
        tensors[loss_key] = loss.detach().reshape(1)
        summary[f"step{step}"] = {
            "loss": loss.item(),
            "active_triplets": int((hinge > 0).sum()),
            "min_abs_hinge": hinge.abs().min().item(),
            "min_abs_grad": min(float(q.grad.abs().min()) for q in model.parameters()),
        }
        for name, param in zip(names, model.parameters()):
            tensors[grad_prefix + name] = param.grad.detach().clone()
            tensors[updated_prefix + name] = param.detach().clone()
            previous, m, v = spec[name]
            spec[name] = adam_spec(previous, param.grad, m, v, step)
            if (spec[name][0] - param.detach()).abs().max().item() > 1e-12:
                raise RuntimeError(f"adam_spec disagrees with torch.optim.Adam on {name}")
    return {k: t.float().contiguous() for k, t in tensors.items()}, summary


def versions() -> dict:
    found = {name: metadata.version(name) for name in ("torch", "numpy", "safetensors")}
    found["python"] = platform.python_version()
    return found


def write_reference_json(out: Path, info: dict) -> None:
    info = {"generator": "tools/fixtures_retriever/generate_retriever.py", "seed": SEED, "versions": versions(), **info}
    (out / "reference.json").write_text(json.dumps(info, indent=2) + "\n")


def shapes(tensors: dict) -> dict:
    return {name: list(t.shape) for name, t in tensors.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    repo = Path(__file__).resolve().parents[2]
    parser.add_argument("--out", type=Path, default=repo / "fixtures/retriever")
    args = parser.parse_args()
    torch.manual_seed(SEED)
    gen = torch.Generator().manual_seed(SEED)
    rng = np.random.default_rng(SEED)

    inputs = key_rows(rng, N_EMBED, TINY.video_dim)
    anchor = key_rows(rng, N_TRIPLETS, TINY.video_dim)
    # Positives: the anchor plus noise that grows along the batch, so the hinge is
    # active for some triplets and inactive for others. Negatives: unrelated rows.
    noise = key_rows(rng, N_TRIPLETS, TINY.video_dim) - key_rows(rng, N_TRIPLETS, TINY.video_dim)
    scale = torch.linspace(0.05, 1.0, N_TRIPLETS).unsqueeze(1)
    batch = {"anchor": anchor, "positive": anchor + scale * noise, "negative": key_rows(rng, N_TRIPLETS, TINY.video_dim)}

    for config, name, with_training in ((TINY, "tiny", True), (LN_OFF, "ln-off", False)):
        model = Retriever(config).eval()
        randomise(model, gen)
        out = args.out / name
        save_model(model, out)
        with torch.no_grad():
            embedding = model.double()(inputs.double())
            norms = embedding.norm(dim=-1)
        model.float()
        embed_ref = {"input": inputs, "embedding": embedding.float().contiguous()}
        save_file(embed_ref, str(out / "reference.safetensors"))
        info = {
            "config": config.to_json_dict(),
            "computed_in": "float64 from the f32 weights, stored as f32",
            "reference.safetensors": shapes(embed_ref),
            "embedding_norm_range": [float(norms.min()), float(norms.max())],
        }
        if with_training:
            summaries = {}
            for normalize, file_name in ((True, "step_reference.safetensors"), (False, "step_reference_raw.safetensors")):
                fresh = Retriever(config)
                fresh.load_state_dict(model.state_dict())
                tensors, summary = training_reference(fresh, batch, normalize)
                tensors.update(batch)
                save_file(tensors, str(out / file_name))
                summaries[file_name] = {"tensors": shapes(tensors), **summary}
            info.update(
                {
                    "loss": f"nn.TripletMarginLoss(margin={MARGIN}, p=2), mean over the batch, "
                    f"distance ||x1 - x2 + {DISTANCE_EPS}||_2",
                    "optimizer": {"name": "torch.optim.Adam", **ADAM},
                    "steps": "two steps on the same batch, starting from retriever.safetensors",
                    **summaries,
                }
            )
        write_reference_json(out, info)
        print(name, json.dumps({k: v for k, v in info.items() if k.startswith("step") or k == "embedding_norm_range"}))


if __name__ == "__main__":
    main()
