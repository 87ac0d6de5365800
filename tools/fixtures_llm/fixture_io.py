"""Shared helpers for the LLM / Video-LLaVA fixture generators: seeding, weight
initialisation, atomic file writes and the provenance block of reference.json."""

import json
import os
import platform
import shutil
import tempfile

import safetensors
import safetensors.torch
import tokenizers
import torch
import transformers

REPO_ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
FIXTURES = os.path.join(REPO_ROOT, "fixtures")


def seed_everything(seed: int) -> torch.Generator:
    """Seed torch globally (model constructors draw from it) and return a generator."""
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def versions() -> dict:
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "transformers": transformers.__version__,
        "tokenizers": tokenizers.__version__,
        "safetensors": safetensors.__version__,
    }


@torch.no_grad()
def init_weights(model: torch.nn.Module, gen: torch.Generator, output_gain: float = 3.0) -> None:
    """Replace HF's tiny default init (std 0.02, zero biases, unit norms) with one that
    makes every tensor matter: biases ~N(0, 0.1), norm weights 1 + N(0, 0.1), matrices
    ~N(0, 1/fan_in), embeddings ~N(0, 1). The output head gets `output_gain` / sqrt(hidden)
    so logits have O(1) spread and greedy argmax margins are not razor thin. A tied table
    gets 1/sqrt(hidden): any larger and each token's own embedding (still in the residual
    stream) dominates its logit, so greedy decoding just repeats the last token."""
    output_embeddings = model.get_output_embeddings()
    tied = output_embeddings is not None and output_embeddings.weight is model.get_input_embeddings().weight
    for name, param in model.named_parameters():
        noise = torch.randn(param.shape, generator=gen, dtype=torch.float32)
        if name.endswith("bias"):
            value = 0.1 * noise
        elif "norm" in name:
            value = 1.0 + 0.1 * noise
        elif tied and "embed_tokens" in name:
            value = noise / param.shape[1] ** 0.5
        elif name.endswith("lm_head.weight"):
            value = noise * (output_gain / param.shape[1] ** 0.5)
        elif param.dim() < 2 or "embed" in name:
            value = noise
        else:
            fan_in = param[0].numel()
            value = noise / fan_in ** 0.5
        param.copy_(value.to(param.dtype))


def fresh_dir(path: str) -> str:
    """Delete and recreate a fixture directory so no stale file survives a regeneration."""
    shutil.rmtree(path, ignore_errors=True)
    os.makedirs(path)
    return path


def _atomic_write(path: str, write) -> None:
    directory = os.path.dirname(path)
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def write_json(path: str, value) -> None:
    data = (json.dumps(value, indent=2, ensure_ascii=False) + "\n").encode("utf-8")
    _atomic_write(path, lambda f: f.write(data))


def write_safetensors(path: str, tensors: dict, metadata: dict | None = None) -> None:
    tensors = {k: v.detach().contiguous() for k, v in tensors.items()}
    data = safetensors.torch.save(tensors, metadata=metadata)
    _atomic_write(path, lambda f: f.write(data))


def read_json(path: str):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def tensor_index(tensors: dict) -> dict:
    """name -> {dtype, shape} summary for reference.json."""
    return {
        name: {"dtype": str(t.dtype).removeprefix("torch."), "shape": list(t.shape)}
        for name, t in sorted(tensors.items())
    }


def checkpoint_tensor_names(directory: str) -> dict:
    """Every tensor stored in the directory's model*.safetensors files, with dtype/shape."""
    found = {}
    for file in sorted(os.listdir(directory)):
        if file.startswith("model") and file.endswith(".safetensors"):
            with safetensors.safe_open(os.path.join(directory, file), "pt") as f:
                for name in f.keys():
                    t = f.get_slice(name)
                    found[name] = {"dtype": t.get_dtype(), "shape": list(t.get_shape()), "file": file}
    return dict(sorted(found.items()))


def greedy_margins(logits: torch.Tensor) -> torch.Tensor:
    """top1 - top2 logit per row: how far each greedy choice is from a tie."""
    top = torch.topk(logits.float(), 2, dim=-1).values
    return top[..., 0] - top[..., 1]
