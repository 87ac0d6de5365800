"""A 2-layer LLaMA-7B-shaped checkpoint in PyTorch .bin shards, for timing the `.bin` reader
and `ragdrive convert` by hand (never committed, never run by tests):

    python tools/fixtures_torch/seven_b_shaped.py OUT_DIR [--dtype bf16|f32] [--shard-size 2GB]

Random weights (seeded) with LLaMA-7B's widths (hidden 4096, intermediate 11008, 32 heads,
vocab 32000) and 2 layers, as `pytorch_model-0000i-of-0000n.bin` with
`pytorch_model.bin.index.json` (split as generate.py splits the fixtures), plus `config.json`.
"""

import argparse
import json
from pathlib import Path

import torch
from huggingface_hub import split_torch_state_dict_into_shards

CONFIG = {
    "architectures": ["LlamaForCausalLM"],
    "model_type": "llama",
    "hidden_size": 4096,
    "intermediate_size": 11008,
    "num_attention_heads": 32,
    "num_key_value_heads": 32,
    "num_hidden_layers": 2,
    "max_position_embeddings": 4096,
    "rms_norm_eps": 1e-5,
    "rope_theta": 10000.0,
    "vocab_size": 32000,
    "hidden_act": "silu",
    "tie_word_embeddings": False,
    "bos_token_id": 1,
    "eos_token_id": 2,
}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("out", type=Path)
    p.add_argument("--dtype", choices=["bf16", "f32"], default="bf16")
    p.add_argument("--shard-size", default="2GB")
    a = p.parse_args()
    dtype = {"bf16": torch.bfloat16, "f32": torch.float32}[a.dtype]
    torch.manual_seed(0)
    h, m, v = CONFIG["hidden_size"], CONFIG["intermediate_size"], CONFIG["vocab_size"]
    shapes = {"model.embed_tokens.weight": (v, h), "model.norm.weight": (h,), "lm_head.weight": (v, h)}
    for i in range(CONFIG["num_hidden_layers"]):
        pre = f"model.layers.{i}"
        shapes |= {f"{pre}.self_attn.{x}_proj.weight": (h, h) for x in "qkvo"}
        shapes |= {f"{pre}.mlp.gate_proj.weight": (m, h), f"{pre}.mlp.up_proj.weight": (m, h)}
        shapes |= {f"{pre}.mlp.down_proj.weight": (h, m)}
        shapes |= {f"{pre}.input_layernorm.weight": (h,), f"{pre}.post_attention_layernorm.weight": (h,)}
    sd = {k: (torch.randn(s) * 0.02).to(dtype) for k, s in sorted(shapes.items())}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "config.json").write_text(json.dumps(CONFIG | {"torch_dtype": str(dtype)[6:]}, indent=2) + "\n")
    split = split_torch_state_dict_into_shards(sd, filename_pattern="pytorch_model{suffix}.bin", max_shard_size=a.shard_size)
    for file, names in split.filename_to_tensors.items():
        torch.save({n: sd[n] for n in names}, a.out / file)
    index = {"metadata": split.metadata, "weight_map": split.tensor_to_filename}
    (a.out / "pytorch_model.bin.index.json").write_text(json.dumps(index, indent=2, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
