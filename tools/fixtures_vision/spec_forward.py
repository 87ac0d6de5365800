"""The LanguageBind video tower forward written out op by op from a state dict.

This is the specification the Rust engine mirrors (README.md describes the same steps in
words). generate_video_tower.py checks it against LanguageBind's own code, so the written
description cannot drift from what the reference computes.
"""

import math

import torch
import torch.nn.functional as F


def layer_norm(x, w, prefix, eps):
    return F.layer_norm(x, x.shape[-1:], w[f"{prefix}.weight"], w[f"{prefix}.bias"], eps)


def linear(x, w, prefix, bias=True):
    return F.linear(x, w[f"{prefix}.weight"], w[f"{prefix}.bias"] if bias else None)


def attention(x, w, prefix, heads):
    """CLIPAttention: q scaled by head_dim^-0.5, softmax over keys, no mask, biases on all four."""
    seqs, length, dim = x.shape
    head_dim = dim // heads

    def split(t):
        return t.reshape(seqs, length, heads, head_dim).transpose(1, 2)

    q = split(linear(x, w, f"{prefix}.q_proj") * head_dim**-0.5)
    k = split(linear(x, w, f"{prefix}.k_proj"))
    v = split(linear(x, w, f"{prefix}.v_proj"))
    probs = torch.softmax(q @ k.transpose(-1, -2), dim=-1)
    out = (probs @ v).transpose(1, 2).reshape(seqs, length, dim)
    return linear(out, w, f"{prefix}.out_proj")


def gelu_erf(x):
    return 0.5 * x * (1.0 + torch.erf(x / math.sqrt(2.0)))


def encoder_layer(h, w, prefix, cfg, frames):
    """h: [clips * T, N, D], clip-major. Temporal block, then the usual pre-LN CLIP block."""
    bt, n, d = h.shape
    clips = bt // frames
    eps, heads = cfg["layer_norm_eps"], cfg["num_attention_heads"]
    # [clips*T, N, D] -> [clips, T, N, D]; temporal_embedding [1, T, D] is added per frame.
    h = h.reshape(clips, frames, n, d) + w[f"{prefix}.temporal_embedding"][0, :frames, None, :]
    residual = h
    # Attention over the T frames, one sequence per (clip, token position), CLS included.
    per_token = h.permute(0, 2, 1, 3).reshape(clips * n, frames, d)
    t = attention(layer_norm(per_token, w, f"{prefix}.temporal_layer_norm1", eps), w, f"{prefix}.temporal_attn", heads)
    h = residual + t.reshape(clips, n, frames, d).permute(0, 2, 1, 3)
    h = h.reshape(bt, n, d)
    h = h + attention(layer_norm(h, w, f"{prefix}.layer_norm1", eps), w, f"{prefix}.self_attn", heads)
    mlp = linear(gelu_erf(linear(layer_norm(h, w, f"{prefix}.layer_norm2", eps), w, f"{prefix}.mlp.fc1")), w, f"{prefix}.mlp.fc2")
    return h + mlp


def video_tower(w, cfg, frames_tensor, frames):
    """frames_tensor: [clips * T, 3, H, W] clip-major. Returns (hidden_states list, pooled [clips, D])."""
    assert cfg["hidden_act"] == "gelu"
    eps, p = cfg["layer_norm_eps"], "vision_model"
    patches = F.conv2d(frames_tensor, w[f"{p}.embeddings.patch_embedding.weight"], stride=cfg["patch_size"])
    patches = patches.flatten(2).transpose(1, 2)  # [BT, grid*grid, D], row-major over the grid
    cls = w[f"{p}.embeddings.class_embedding"].expand(patches.shape[0], 1, -1)
    h = torch.cat([cls, patches], dim=1) + w[f"{p}.embeddings.position_embedding.weight"]
    h = layer_norm(h, w, f"{p}.pre_layrnorm", eps)
    hidden_states = [h]
    for i in range(cfg["num_hidden_layers"]):
        h = encoder_layer(h, w, f"{p}.encoder.layers.{i}", cfg, frames)
        hidden_states.append(h)
    cls_out = layer_norm(h[:, 0, :], w, f"{p}.post_layernorm", eps)
    pooled = cls_out.reshape(-1, frames, cls_out.shape[-1]).mean(dim=1)
    return hidden_states, pooled
