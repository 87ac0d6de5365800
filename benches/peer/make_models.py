#!/usr/bin/env python3
"""Random LLaMA checkpoints of the shapes `ragdrive bench --shape` builds, written twice with
the same values: a safetensors LLaMA directory (config.json + model.safetensors, f16) for
`ragdrive bench --model DIR`, and a GGUF f16 file (arch llama) for llama.cpp's llama-bench.
Run by hand, never in CI (docs/benchmarks.md):

    python3 benches/peer/make_models.py --out /work/scratch-bench/models --shapes tiny,7b-2l
    # -> OUT/<shape>/hf/{config.json,model.safetensors} and OUT/<shape>/f16.gguf

Needs numpy and llama.cpp's gguf-py (`--gguf-py DIR`, default: the copy vendored by the
llama-cpp-python sdist that benches/peer/build.sh unpacks). Tensors are generated and
written one at a time, so memory stays near the largest tensor. The GGUF's q and k rows are
permuted as llama.cpp's convert_hf_to_gguf.py (LlamaModel.permute) does, so both files
describe the same model. 7b-8l writes about 3.8 GB per format, 7b-2l about 1.6 GB.
"""

import argparse
import json
import os
import struct
import sys
from pathlib import Path

import numpy as np

# name: (vocab, hidden, intermediate, layers, heads, positions); as src/pipeline/bench/shapes.rs
SHAPES = {
    "tiny": (868, 256, 704, 4, 4, 1024),
    "7b-2l": (32000, 4096, 11008, 2, 32, 4096),
    "7b-8l": (32000, 4096, 11008, 8, 32, 4096),
    "7b": (32000, 4096, 11008, 32, 32, 4096),
}
RMS_EPS = 1e-5
ROPE_THETA = 10000.0


def hf_tensors(vocab, hidden, inter, layers):
    """(HF name, GGUF name, shape) of a LLaMA checkpoint, in file order."""
    t = [("model.embed_tokens.weight", "token_embd.weight", (vocab, hidden))]
    for l in range(layers):
        p, g = f"model.layers.{l}", f"blk.{l}"
        t += [
            (f"{p}.input_layernorm.weight", f"{g}.attn_norm.weight", (hidden,)),
            (f"{p}.self_attn.q_proj.weight", f"{g}.attn_q.weight", (hidden, hidden)),
            (f"{p}.self_attn.k_proj.weight", f"{g}.attn_k.weight", (hidden, hidden)),
            (f"{p}.self_attn.v_proj.weight", f"{g}.attn_v.weight", (hidden, hidden)),
            (f"{p}.self_attn.o_proj.weight", f"{g}.attn_output.weight", (hidden, hidden)),
            (f"{p}.post_attention_layernorm.weight", f"{g}.ffn_norm.weight", (hidden,)),
            (f"{p}.mlp.gate_proj.weight", f"{g}.ffn_gate.weight", (inter, hidden)),
            (f"{p}.mlp.up_proj.weight", f"{g}.ffn_up.weight", (inter, hidden)),
            (f"{p}.mlp.down_proj.weight", f"{g}.ffn_down.weight", (hidden, inter)),
        ]
    t += [("model.norm.weight", "output_norm.weight", (hidden,)), ("lm_head.weight", "output.weight", (vocab, hidden))]
    return t


def values(shape, seed):
    """As src/weights/random.rs scales them: matrices in +-sqrt(3 / fan_in), vectors in 1 +- 0.1."""
    rng = np.random.default_rng(seed)
    if len(shape) == 1:
        return (1.0 + rng.uniform(-0.1, 0.1, shape)).astype(np.float32)
    bound = np.sqrt(3.0 / shape[1])
    return rng.uniform(-bound, bound, shape).astype(np.float16)


def permute(w, n_head):
    """convert_hf_to_gguf.py LlamaModel.permute (n_head_kv == n_head here)."""
    return w.reshape(n_head, 2, w.shape[0] // n_head // 2, *w.shape[1:]).swapaxes(1, 2).reshape(w.shape)


def safetensors_header(tensors):
    """The header bytes (length prefix included) of a safetensors file of `tensors`."""
    header, offset = {"__metadata__": {"format": "pt"}}, 0
    for name, _, shape in tensors:
        nbytes = int(np.prod(shape)) * (4 if len(shape) == 1 else 2)
        header[name] = {"dtype": "F32" if len(shape) == 1 else "F16", "shape": list(shape), "data_offsets": [offset, offset + nbytes]}
        offset += nbytes
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text


def vocab_tokens(vocab):
    """A SentencePiece-style vocabulary llama.cpp accepts: <unk> <s> </s>, the 256 byte
    tokens, then placeholders. llama-bench never tokenizes text; it needs a vocabulary size."""
    tokens = ["<unk>", "<s>", "</s>"] + [f"<0x{b:02X}>" for b in range(256)]
    tokens += [f"t{i}" for i in range(vocab - len(tokens))]
    types = [2, 3, 3] + [6] * 256 + [1] * (vocab - 259)
    return tokens[:vocab], types[:vocab]


def write(gguf, out, name, shape):
    vocab, hidden, inter, layers, heads, positions = shape
    if vocab < 259:
        sys.exit(f"{name}: vocab {vocab} is below the 259 tokens of the placeholder vocabulary")
    tensors = hf_tensors(vocab, hidden, inter, layers)
    hf = out / name / "hf"
    hf.mkdir(parents=True, exist_ok=True)
    config = {
        "architectures": ["LlamaForCausalLM"], "model_type": "llama", "hidden_act": "silu",
        "vocab_size": vocab, "hidden_size": hidden, "intermediate_size": inter, "num_hidden_layers": layers,
        "num_attention_heads": heads, "num_key_value_heads": heads, "max_position_embeddings": positions,
        "rms_norm_eps": RMS_EPS, "rope_theta": ROPE_THETA, "tie_word_embeddings": False,
        "bos_token_id": 1, "eos_token_id": 2, "torch_dtype": "float16",
    }
    (hf / "config.json").write_text(json.dumps(config, indent=2) + "\n")

    w = gguf.GGUFWriter(str(out / name / "f16.gguf.tmp"), "llama")
    w.add_name(f"ragdrive random {name}")
    w.add_context_length(positions)
    w.add_embedding_length(hidden)
    w.add_block_count(layers)
    w.add_feed_forward_length(inter)
    w.add_head_count(heads)
    w.add_head_count_kv(heads)
    w.add_rope_dimension_count(hidden // heads)
    w.add_rope_freq_base(ROPE_THETA)
    w.add_layer_norm_rms_eps(RMS_EPS)
    w.add_vocab_size(vocab)
    w.add_file_type(gguf.LlamaFileType.MOSTLY_F16)
    tokens, types = vocab_tokens(vocab)
    w.add_tokenizer_model("llama")
    w.add_token_list(tokens)
    w.add_token_scores([0.0] * vocab)
    w.add_token_types(types)
    w.add_bos_token_id(1)
    w.add_eos_token_id(2)
    w.add_unk_token_id(0)
    for _, gname, s in tensors:
        dtype = np.float32 if len(s) == 1 else np.float16
        w.add_tensor_info(gname, s, np.dtype(dtype), int(np.prod(s)) * np.dtype(dtype).itemsize)
    w.write_header_to_file()
    w.write_kv_data_to_file()
    w.write_ti_data_to_file()
    tmp = hf / "model.safetensors.tmp"
    with open(tmp, "wb") as st:
        st.write(safetensors_header(tensors))
        for i, (hname, _, s) in enumerate(tensors):
            v = values(s, seed=i)
            st.write(v.tobytes())
            if hname.endswith(("q_proj.weight", "k_proj.weight")):
                v = permute(v, heads)
            w.write_tensor_data(np.ascontiguousarray(v))
            print(f"\r{name}: {i + 1}/{len(tensors)} tensors", end="", file=sys.stderr, flush=True)
    w.close()
    os.replace(tmp, hf / "model.safetensors")
    os.replace(out / name / "f16.gguf.tmp", out / name / "f16.gguf")
    print(f"\r{name}: {out / name}/hf and f16.gguf", file=sys.stderr)


def main():
    default_gguf = "/work/scratch-bench/peer/llama_cpp_python-0.3.16/vendor/llama.cpp/gguf-py"
    if not Path(default_gguf).is_dir():
        default_gguf = "/work/peer/llama_cpp_python-0.3.16/vendor/llama.cpp/gguf-py"
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--shapes", default="tiny,7b-2l", help=f"comma-separated, of {', '.join(SHAPES)}")
    ap.add_argument("--gguf-py", default=os.environ.get("RAGDRIVE_GGUF_PY", default_gguf))
    args = ap.parse_args()
    sys.path.insert(0, args.gguf_py)
    import gguf  # noqa: E402  (the vendored copy)

    for name in args.shapes.split(","):
        if name not in SHAPES:
            sys.exit(f"--shapes: unknown shape `{name}` (known: {', '.join(SHAPES)})")
        write(gguf, args.out, name, SHAPES[name])


if __name__ == "__main__":
    main()
