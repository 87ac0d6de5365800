"""The hybrid-embedding retriever MLP in PyTorch, in the layout of `retriever.json`.

RAG-Driver's `retrieval/train.py` builds `LayerNorm(1052)` and an `nn.Sequential` of
Linear/GELU pairs (state-dict keys `layer_norm.*`, `layers.0`, `layers.2`, ...). This
module computes the same function with ragdrive's key names: `norm.{weight,bias}` and
`layers.{i}.{weight,bias}` with i = 0, 1, 2, ... (RAG-Driver's `layers.{2i}`), and adds
the final L2 normalisation that the cosine-similarity lookup implies.
"""

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

NORMALIZE_EPS = 1e-12  # F.normalize default: x / max(||x||_2, eps)


@dataclass
class RetrieverConfig:
    video_dim: int
    signal_dim: int
    dims: list  # output width of each Linear layer, in order
    layer_norm: bool
    layer_norm_eps: float = 1e-5
    activation: str = "gelu"  # erf GELU between layers, none after the last

    @property
    def input_dim(self) -> int:
        return self.video_dim + self.signal_dim

    def to_json_dict(self) -> dict:
        return asdict(self)


class Retriever(nn.Module):
    """input [N, video_dim + signal_dim] (video embedding first, then the 28 signals:
    speed x7, curvature x7, acceleration x7, course x7) -> [N, dims[-1]], unit L2 norm."""

    def __init__(self, config: RetrieverConfig):
        super().__init__()
        if config.activation != "gelu":
            raise ValueError(f"unsupported activation {config.activation!r}")
        self.config = config
        self.norm = nn.LayerNorm(config.input_dim, eps=config.layer_norm_eps) if config.layer_norm else None
        widths = [config.input_dim, *config.dims]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths, widths[1:]))

    def project(self, x: torch.Tensor) -> torch.Tensor:
        """The MLP output before normalisation (what RAG-Driver's MLP.forward returns)."""
        if self.norm is not None:
            x = self.norm(x)
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i + 1 < len(self.layers):
                x = F.gelu(x)  # approximate="none": 0.5 x (1 + erf(x / sqrt 2))
        return x

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.project(x), p=2.0, dim=-1, eps=NORMALIZE_EPS)
