"""Random LLaMA weights for the independent benchmark, written twice: as an HF directory
(config.json + one f16 model.safetensors, for `ragdrive bench --model`) and as a GGUF f16
file (llama.cpp's names and row order, for llama-bench), then read back and compared.

The distribution follows HF's LlamaPreTrainedModel init: every matrix normal with std
`initializer_range` (0.02); the RMS norms are 1 plus a little noise so that they are not all
the same value. One numpy Generator seeded once makes the whole model.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import gguf
import numpy as np
from safetensors.numpy import load_file, save_file

SEED = 0x1DE9  # this harness's own seed
INIT_STD = 0.02  # HF LlamaConfig.initializer_range
NORM_NOISE = 0.01
RMS_EPS = 1e-5
ROPE_THETA = 10000.0


@dataclass(frozen=True)
class Shape:
    vocab: int
    hidden: int
    mlp: int
    heads: int
    layers: int
    positions: int

    @property
    def head_dim(self) -> int:
        return self.hidden // self.heads

    def params(self) -> int:
        """Parameters of the whole model: untied embedding and head, norms included."""
        h, m = self.hidden, self.mlp
        per_layer = 4 * h * h + 3 * h * m + 2 * h
        return self.layers * per_layer + 2 * self.vocab * h + h


SHAPES = {
    # the bundled demo model's decoder (assets/model/config.json)
    "tiny": Shape(vocab=868, hidden=256, mlp=704, heads=4, layers=4, positions=1024),
    # Vicuna-7B cut to two layers
    "7b-2l": Shape(vocab=32000, hidden=4096, mlp=11008, heads=32, layers=2, positions=4096),
}


def hf_tensor_shapes(s: Shape) -> dict[str, tuple[int, ...]]:
    """HF names and [out, in] shapes (torch Linear layout), in checkpoint order."""
    h, m = s.hidden, s.mlp
    shapes: dict[str, tuple[int, ...]] = {"model.embed_tokens.weight": (s.vocab, h)}
    for i in range(s.layers):
        p = f"model.layers.{i}."
        for proj in "qkvo":
            shapes[f"{p}self_attn.{proj}_proj.weight"] = (h, h)
        shapes[f"{p}mlp.gate_proj.weight"] = (m, h)
        shapes[f"{p}mlp.up_proj.weight"] = (m, h)
        shapes[f"{p}mlp.down_proj.weight"] = (h, m)
        shapes[f"{p}input_layernorm.weight"] = (h,)
        shapes[f"{p}post_attention_layernorm.weight"] = (h,)
    shapes["model.norm.weight"] = (h,)
    shapes["lm_head.weight"] = (s.vocab, h)
    return shapes


def gguf_name(hf: str) -> str:
    """llama.cpp's tensor name for an HF LLaMA tensor name (gguf-py's tensor_mapping)."""
    fixed = {
        "model.embed_tokens.weight": "token_embd.weight",
        "model.norm.weight": "output_norm.weight",
        "lm_head.weight": "output.weight",
    }
    if hf in fixed:
        return fixed[hf]
    _, _, layer, rest = hf.split(".", 3)
    part = {
        "self_attn.q_proj.weight": "attn_q",
        "self_attn.k_proj.weight": "attn_k",
        "self_attn.v_proj.weight": "attn_v",
        "self_attn.o_proj.weight": "attn_output",
        "mlp.gate_proj.weight": "ffn_gate",
        "mlp.up_proj.weight": "ffn_up",
        "mlp.down_proj.weight": "ffn_down",
        "input_layernorm.weight": "attn_norm",
        "post_attention_layernorm.weight": "ffn_norm",
    }[rest]
    return f"blk.{layer}.{part}.weight"


def rope_rows_to_gguf(w: np.ndarray, heads: int) -> np.ndarray:
    """HF keeps each head's rotary pairs as (i, i + d/2) (rotate_half); ggml's normal rope
    pairs rows (2i, 2i + 1). Within each head, row i of the first half goes to 2i and row i
    of the second half to 2i + 1: convert_hf_to_gguf.py's LlamaModel.permute."""
    rows = w.shape[0]
    half = rows // heads // 2
    return w.reshape(heads, 2, half, *w.shape[1:]).swapaxes(1, 2).reshape(w.shape)


def rope_rows_to_hf(w: np.ndarray, heads: int) -> np.ndarray:
    """The inverse of rope_rows_to_gguf."""
    rows = w.shape[0]
    half = rows // heads // 2
    return w.reshape(heads, half, 2, *w.shape[1:]).swapaxes(1, 2).reshape(w.shape)


def check_rope_order(heads: int = 3, head_dim: int = 8) -> None:
    """The permutation against its definition on row numbers: within each head, GGUF row
    2i is HF row i and GGUF row 2i + 1 is HF row i + head_dim / 2; and it inverts."""
    hf = np.arange(heads * head_dim)[:, None] * np.ones((1, 2), dtype=np.int64)
    g = rope_rows_to_gguf(hf, heads)[:, 0]
    half = head_dim // 2
    for h in range(heads):
        for i in range(half):
            base = h * head_dim
            if g[base + 2 * i] != base + i or g[base + 2 * i + 1] != base + i + half:
                raise AssertionError(f"rope row order wrong at head {h} pair {i}: {g.tolist()}")
    if not np.array_equal(rope_rows_to_hf(rope_rows_to_gguf(hf, heads), heads), hf):
        raise AssertionError("rope_rows_to_hf does not invert rope_rows_to_gguf")


def is_rope_projection(hf: str) -> bool:
    return hf.endswith(("q_proj.weight", "k_proj.weight"))


def random_weights(s: Shape) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(SEED)
    out = {}
    for name, shape in hf_tensor_shapes(s).items():
        if len(shape) == 1:
            w = 1.0 + NORM_NOISE * rng.standard_normal(shape, dtype=np.float32)
        else:
            w = INIT_STD * rng.standard_normal(shape, dtype=np.float32)
        out[name] = w.astype(np.float16)
    return out


def hf_config(s: Shape) -> dict:
    return {
        "architectures": ["LlamaForCausalLM"],
        "model_type": "llama",
        "torch_dtype": "float16",
        "vocab_size": s.vocab,
        "hidden_size": s.hidden,
        "intermediate_size": s.mlp,
        "num_hidden_layers": s.layers,
        "num_attention_heads": s.heads,
        "num_key_value_heads": s.heads,
        "max_position_embeddings": s.positions,
        "rms_norm_eps": RMS_EPS,
        "rope_theta": ROPE_THETA,
        "rope_scaling": None,
        "hidden_act": "silu",
        "attention_bias": False,
        "mlp_bias": False,
        "tie_word_embeddings": False,
        "initializer_range": INIT_STD,
        "bos_token_id": 1,
        "eos_token_id": 2,
    }


def spm_vocab(size: int) -> tuple[list[str], list[float], list[int]]:
    """A SentencePiece-style vocabulary as llama.cpp's "llama" tokenizer loads it: <unk>,
    <s>, </s> at 0, 1, 2 (its default unk / bos / eos ids), the 256 byte tokens <0xNN> (it
    looks up <0x0A> for the newline token), then plain pieces up to the model's vocab."""
    T = gguf.TokenType
    tokens = ["<unk>", "<s>", "</s>"] + [f"<0x{b:02X}>" for b in range(256)]
    types = [T.UNKNOWN, T.CONTROL, T.CONTROL] + [T.BYTE] * 256
    if size < len(tokens):
        raise ValueError(f"vocab {size} is smaller than the {len(tokens)} special and byte tokens")
    plain = size - len(tokens)
    tokens += [f"\u2581w{i}" for i in range(plain)]
    types += [T.NORMAL] * plain
    scores = [0.0] * (size - plain) + [-float(i) for i in range(plain)]
    return tokens, scores, [int(t) for t in types]


def write_hf(dir: Path, s: Shape, weights: dict[str, np.ndarray]) -> None:
    dir.mkdir(parents=True, exist_ok=True)
    (dir / "config.json").write_text(json.dumps(hf_config(s), indent=2) + "\n")
    save_file(weights, str(dir / "model.safetensors"), metadata={"format": "pt"})


def write_gguf(path: Path, name: str, s: Shape, weights: dict[str, np.ndarray]) -> None:
    w = gguf.GGUFWriter(str(path), "llama")
    w.add_name(f"independent-{name}")
    w.add_file_type(gguf.LlamaFileType.MOSTLY_F16)
    w.add_context_length(s.positions)
    w.add_embedding_length(s.hidden)
    w.add_block_count(s.layers)
    w.add_feed_forward_length(s.mlp)
    w.add_head_count(s.heads)
    w.add_head_count_kv(s.heads)
    w.add_rope_dimension_count(s.head_dim)
    w.add_rope_freq_base(ROPE_THETA)
    w.add_layer_norm_rms_eps(RMS_EPS)
    w.add_vocab_size(s.vocab)
    tokens, scores, types = spm_vocab(s.vocab)
    w.add_tokenizer_model("llama")
    w.add_token_list(tokens)
    w.add_token_scores(scores)
    w.add_token_types(types)
    w.add_bos_token_id(1)
    w.add_eos_token_id(2)
    w.add_unk_token_id(0)
    for hf, t in weights.items():
        if is_rope_projection(hf):
            t = rope_rows_to_gguf(t, s.heads)
        elif t.ndim == 1:
            t = t.astype(np.float32)  # convert_hf_to_gguf keeps 1-D tensors in f32
        w.add_tensor(gguf_name(hf), t)
    w.write_header_to_file()
    w.write_kv_data_to_file()
    w.write_tensors_to_file()
    w.close()


def check_written(hf_dir: Path, gguf_path: Path, s: Shape, weights: dict[str, np.ndarray]) -> None:
    """Reads both files back: the safetensors equal the generated arrays, and every GGUF
    tensor (q / k un-permuted) equals its HF tensor bit for bit, with the shape, type and
    vocabulary llama.cpp expects. Raises on the first difference."""
    st = load_file(str(hf_dir / "model.safetensors"))
    if set(st) != set(weights):
        raise AssertionError(f"{hf_dir}: tensors {sorted(set(st) ^ set(weights))} differ")
    reader = gguf.GGUFReader(str(gguf_path))
    by_name = {t.name: t for t in reader.tensors}
    if len(by_name) != len(weights):
        raise AssertionError(f"{gguf_path}: {len(by_name)} tensors, expected {len(weights)}")
    F = gguf.GGMLQuantizationType
    for hf, want in weights.items():
        if not np.array_equal(st[hf], want):
            raise AssertionError(f"{hf_dir}: {hf} differs from the generated array")
        t = by_name[gguf_name(hf)]
        data = np.asarray(t.data)
        if want.ndim == 1:
            ok = t.tensor_type == F.F32 and np.array_equal(data, want.astype(np.float32))
        else:
            # GGUF lists dims innermost first: [in, out] for a [out, in] matrix
            if t.tensor_type != F.F16 or list(t.shape) != list(want.shape[::-1]):
                raise AssertionError(f"{t.name}: {t.tensor_type.name} {list(t.shape)}")
            if is_rope_projection(hf):
                data = rope_rows_to_hf(data.reshape(want.shape), s.heads)
            ok = np.array_equal(data.reshape(want.shape), want)
        if not ok:
            raise AssertionError(f"{gguf_path}: {t.name} differs from {hf}")
        if is_rope_projection(hf) and np.array_equal(np.asarray(t.data).reshape(want.shape), want):
            raise AssertionError(f"{t.name} was written unpermuted")
    tokens = reader.fields["tokenizer.ggml.tokens"]
    if len(tokens.data) != s.vocab:
        raise AssertionError(f"{gguf_path}: {len(tokens.data)} tokens, vocab {s.vocab}")


def make(out: Path, name: str) -> tuple[Path, Path]:
    """Writes <out>/<name>/hf and <out>/<name>/f16.gguf unless both exist; returns them."""
    check_rope_order()
    s = SHAPES[name]
    hf_dir, gguf_path = out / name / "hf", out / name / "f16.gguf"
    if (hf_dir / "model.safetensors").exists() and gguf_path.exists():
        return hf_dir, gguf_path
    weights = random_weights(s)
    write_hf(hf_dir, s, weights)
    write_gguf(gguf_path, name, s, weights)
    check_written(hf_dir, gguf_path, s, weights)
    print(f"{name}: wrote {hf_dir} and {gguf_path}, read back equal (q/k un-permuted)", flush=True)
    return hf_dir, gguf_path
