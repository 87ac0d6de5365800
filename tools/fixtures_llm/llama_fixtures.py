"""Part A: tiny random `LlamaForCausalLM` checkpoints in HF layout plus reference outputs.

Every reference is computed from the checkpoint as written to disk, reloaded with
`from_pretrained(dtype=float32)` (stored values upcast exactly, eager attention, CPU), so
the engine is compared against exactly the weights it loads."""

import os
import shutil
from dataclasses import dataclass, field

import safetensors.torch
import torch
from transformers import (
    AutoModelForCausalLM,
    AutoTokenizer,
    CLIPVisionConfig,
    LlamaConfig,
    LlamaForCausalLM,
    VideoLlavaConfig,
    VideoLlavaForConditionalGeneration,
)

from driving_tokenizer import TOKENIZER_PROBES, build_tokenizer, save_tokenizer
from reference_outputs import BOS, EOS, PAD, UnusablePrompt, compute_reference, usability_rule
from fixture_io import (
    FIXTURES,
    checkpoint_tensor_names,
    fresh_dir,
    greedy_margins,
    init_weights,
    read_json,
    seed_everything,
    tensor_index,
    versions,
    write_json,
    write_safetensors,
)

LLAMA_DIR = os.path.join(FIXTURES, "llama")
PROMPT_LEN = 40
GREEDY_TOKENS = 24
PROMPT_ATTEMPTS = 50  # prompts are drawn from successive seeds until one is usable
REFERENCE_COMPUTE = (
    "Checkpoint reloaded from this directory with from_pretrained(dtype=torch.float32, "
    "attn_implementation='eager') on CPU: the stored weights upcast exactly to f32, all math in f32."
)


@dataclass
class LlamaSpec:
    name: str
    seed: int
    dtype: torch.dtype
    config: dict
    shards: int = 1
    with_tokenizer: bool = False
    # Rewrite config.json in the transformers-4 spelling (top-level rope_theta, torch_dtype,
    # no head_dim) so the engine's config reader sees both spellings across the fixtures.
    legacy_config: bool = False
    notes: list[str] = field(default_factory=list)


SPECS = [
    LlamaSpec(
        name="f32-gqa",
        seed=1001,
        dtype=torch.float32,
        config=dict(
            vocab_size=400, hidden_size=60, intermediate_size=97, num_hidden_layers=2,
            num_attention_heads=6, num_key_value_heads=2, rms_norm_eps=1e-5,
            rope_parameters={"rope_type": "default", "rope_theta": 10000.0}, tie_word_embeddings=False,
        ),
        shards=2,
        with_tokenizer=True,
        legacy_config=True,
        notes=[
            "GQA: 6 query heads share 2 KV heads (each KV head serves 3 consecutive query heads, HF repeat_kv).",
            "head_dim = hidden/heads = 10 is implied (config.json has no head_dim key); 5 RoPE frequencies.",
            "config.json uses the transformers-4 spelling: top-level rope_theta and torch_dtype.",
            "Two shards with model.safetensors.index.json.",
        ],
    ),
    LlamaSpec(
        name="bf16-tied",
        seed=1002,
        dtype=torch.bfloat16,
        config=dict(
            vocab_size=300, hidden_size=48, intermediate_size=80, num_hidden_layers=2,
            num_attention_heads=4, num_key_value_heads=2, head_dim=16, rms_norm_eps=1e-6,
            rope_parameters={"rope_type": "default", "rope_theta": 500000.0}, tie_word_embeddings=True,
        ),
        notes=[
            "tie_word_embeddings: true -> no lm_head.weight stored; logits = h @ embed_tokens.weight^T.",
            "head_dim 16 != hidden/heads (12): q_proj is [64, 48], k/v_proj [32, 48], o_proj [48, 64].",
            "RoPE given only as rope_parameters (transformers-5 spelling), theta 500000.",
        ],
    ),
    LlamaSpec(
        name="f16",
        seed=1003,
        dtype=torch.float16,
        config=dict(
            vocab_size=320, hidden_size=64, intermediate_size=112, num_hidden_layers=2,
            num_attention_heads=4, num_key_value_heads=4, rms_norm_eps=1e-5,
            rope_parameters={"rope_type": "default", "rope_theta": 10000.0}, tie_word_embeddings=False,
        ),
        notes=["Plain single-file layout (model.safetensors, no index), MHA (kv heads = heads)."],
    ),
]


def _llama_config(spec: LlamaSpec) -> LlamaConfig:
    return LlamaConfig(
        **spec.config, bos_token_id=BOS, eos_token_id=EOS, max_position_embeddings=256, dtype=spec.dtype
    )


def _to_legacy_config(path: str) -> None:
    cfg = read_json(path)
    rope = cfg.pop("rope_parameters")
    if rope != {"rope_type": "default", "rope_theta": rope["rope_theta"]}:
        raise ValueError(f"{path}: only default RoPE can be written in the legacy spelling, got {rope}")
    cfg["rope_theta"] = rope["rope_theta"]
    cfg.pop("head_dim")
    cfg["torch_dtype"] = cfg.pop("dtype")
    write_json(path, dict(sorted(cfg.items())))


def _save_checkpoint(spec: LlamaSpec, out_dir: str) -> None:
    model = LlamaForCausalLM(_llama_config(spec))
    init_weights(model, seed_everything(spec.seed))
    model = model.to(spec.dtype)
    model.generation_config.pad_token_id = PAD
    # save_pretrained fills shards greedily, so total/shards can spill into an extra shard;
    # a 20% margin over an even split gives exactly `spec.shards` for these sizes.
    total_bytes = sum(p.numel() * p.element_size() for p in model.parameters())
    max_shard = int(total_bytes * 1.2) // spec.shards if spec.shards > 1 else "50GB"
    model.save_pretrained(out_dir, max_shard_size=max_shard)
    shards = [f for f in os.listdir(out_dir) if f.startswith("model") and f.endswith(".safetensors")]
    if len(shards) != spec.shards:
        raise RuntimeError(f"{out_dir}: expected {spec.shards} shard(s), save_pretrained wrote {shards}")
    if spec.legacy_config:
        _to_legacy_config(os.path.join(out_dir, "config.json"))


def _prompt_ids(seed: int, vocab: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    rest = torch.randint(3, vocab, (PROMPT_LEN - 1,), generator=gen)
    return torch.cat([torch.tensor([BOS]), rest]).to(torch.int64)


def reference_for_first_usable_prompt(model, seed: int, vocab: int) -> tuple[dict, int]:
    for attempt in range(PROMPT_ATTEMPTS):
        ids = _prompt_ids(seed + attempt, vocab)
        try:
            return {"ids": ids, **compute_reference(model, ids, GREEDY_TOKENS)}, seed + attempt
        except UnusablePrompt:
            continue
    raise RuntimeError(f"no usable prompt among {PROMPT_ATTEMPTS} seeds from {seed}")


def _reference_json(spec_name: str, out_dir: str, ref: dict, extra: dict) -> dict:
    """The shared reference.json fields; `extra` adds fixture-specific ones."""
    return {
        "fixture": f"llama/{spec_name}",
        "generator": "tools/fixtures_llm/generate.py",
        "versions": versions(),
        "reference_compute": REFERENCE_COMPUTE,
        "prompt": f"ids: BOS(1) then {PROMPT_LEN - 1} uniform random ids in [3, vocab) from "
                  f"torch.Generator().manual_seed(prompt_seed); the first seed for which {usability_rule()}",
        "greedy": {
            "call": f"generate(ids, do_sample=False, max_new_tokens={GREEDY_TOKENS}, eos_token_id={EOS})",
            "eos_token_id": EOS,
            "eos_produced": False,
            "length": GREEDY_TOKENS,
            "min_margin": round(float(ref["greedy_margins"].min()), 5),
        },
        "logits_min_argmax_margin": round(float(greedy_margins(ref["logits"]).min()), 5),
        "reference_tensors": tensor_index(ref),
        "checkpoint_tensors": checkpoint_tensor_names(out_dir),
        **extra,
    }


def _write_reference(out_dir: str, ref: dict, info: dict) -> None:
    write_safetensors(os.path.join(out_dir, "reference.safetensors"), ref)
    write_safetensors(os.path.join(out_dir, "ids_file.safetensors"), {"ids": ref["ids"]})
    write_json(os.path.join(out_dir, "reference.json"), info)


def _tokenizer_reference(out_dir: str, vocab_size: int) -> dict:
    """Write tokenizer.json + tokenizer_config.json; return HF encode/decode references."""
    raw = build_tokenizer(vocab_size)
    direct = save_tokenizer(raw, out_dir)
    auto = AutoTokenizer.from_pretrained(out_dir)
    probes = []
    for text in TOKENIZER_PROBES:
        with_bos = direct(text).input_ids
        without_bos = direct(text, add_special_tokens=False).input_ids
        if auto(text).input_ids != with_bos or raw.encode(text).ids != with_bos:
            raise RuntimeError(f"AutoTokenizer / tokenizers / PreTrainedTokenizerFast disagree on {text!r}")
        probes.append({
            "text": text,
            "ids_with_bos": with_bos,
            "ids_without_bos": without_bos,
            "tokens": direct.convert_ids_to_tokens(with_bos),
            "decode_keep_special": direct.decode(with_bos, skip_special_tokens=False),
            "decode_skip_special": direct.decode(with_bos, skip_special_tokens=True),
        })
    return {
        "tokenizer": {
            "file": "tokenizer.json",
            "built_by": "tools/fixtures_llm/driving_tokenizer.py (BPE trained with the tokenizers library)",
            "vocab_size": raw.get_vocab_size(),
            "special_ids": {"<unk>": 0, "<s>": 1, "</s>": 2},
            "byte_fallback_ids": "<0x00>..<0xFF> = 3..258",
            "reference_api": "PreTrainedTokenizerFast(tokenizer_file=...) == AutoTokenizer.from_pretrained(dir) "
                             "== tokenizers.Tokenizer.encode (asserted equal for every probe)",
            "behaviour": [
                "Metaspace prepend_scheme='first': only the text at offset 0 gets a leading '▁'; text right "
                "after a special token such as '</s>' does not.",
                "Digits are split one per token; characters outside the vocab fall back to <0xNN> bytes.",
                "decode: '▁'->' ', byte-fallback tokens fused into UTF-8, one leading space stripped; "
                "clean_up_tokenization_spaces is false.",
            ],
            "probes": probes,
        }
    }


def _load_f32(out_dir: str):
    return AutoModelForCausalLM.from_pretrained(out_dir, dtype=torch.float32, attn_implementation="eager")


def generate_plain(spec: LlamaSpec) -> dict:
    out_dir = fresh_dir(os.path.join(LLAMA_DIR, spec.name))
    _save_checkpoint(spec, out_dir)
    model = _load_f32(out_dir)
    ref, prompt_seed = reference_for_first_usable_prompt(model, spec.seed, spec.config["vocab_size"])
    extra = {"weights_dtype": str(spec.dtype).removeprefix("torch."), "prompt_seed": prompt_seed,
             "notes": spec.notes}
    if spec.with_tokenizer:
        extra.update(_tokenizer_reference(out_dir, spec.config["vocab_size"]))
    _write_reference(out_dir, ref, _reference_json(spec.name, out_dir, ref, extra))
    return ref


# --- Tensor-name layouts of docs/checkpoints.md, built from the f32-gqa weights ----------------


def _tiny_vision_config() -> CLIPVisionConfig:
    return CLIPVisionConfig(hidden_size=32, intermediate_size=37, num_hidden_layers=1, num_attention_heads=4,
                            image_size=28, patch_size=14, hidden_act="quick_gelu")


def _f32_gqa_state() -> dict:
    src = os.path.join(LLAMA_DIR, "f32-gqa")
    index = read_json(os.path.join(src, "model.safetensors.index.json"))
    state = {}
    for shard in sorted(set(index["weight_map"].values())):
        state.update(safetensors.torch.load_file(os.path.join(src, shard)))
    return state


def _renamed(state: dict, model_prefix: str, head_name: str) -> dict:
    renamed = {}
    for name, tensor in state.items():
        if name == "lm_head.weight":
            renamed[head_name] = tensor
        elif name.startswith("model."):
            renamed[model_prefix + name.removeprefix("model.")] = tensor
        else:
            raise ValueError(f"unexpected tensor {name} in f32-gqa")
    return renamed


LAYOUTS = {
    # What transformers 5 save_pretrained() writes by default (save_original_format=True) and
    # what the published *-hf checkpoints use.
    "hf-port-names": ("language_model.model.", "language_model.lm_head.weight"),
    # The in-memory module names of transformers 5 (save_pretrained(save_original_format=False)).
    "hf-tf5-names": ("model.language_model.", "lm_head.weight"),
}


def generate_renamed(layout: str, expected: dict) -> None:
    """LLM-only VideoLlava checkpoint with the f32-gqa weights under another naming; the
    outputs are recomputed through VideoLlavaForConditionalGeneration and must equal f32-gqa's."""
    model_prefix, head_name = LAYOUTS[layout]
    out_dir = fresh_dir(os.path.join(LLAMA_DIR, layout))
    text_config = LlamaConfig.from_pretrained(os.path.join(LLAMA_DIR, "f32-gqa"))
    # Media token ids just past the vocabulary: never in a prompt, so no text id of the
    # LLM-only fixture can be taken for a placeholder.
    vocab = text_config.vocab_size
    config = VideoLlavaConfig(
        text_config=text_config, vision_config=_tiny_vision_config(), image_token_index=vocab,
        video_token_index=vocab + 1, image_seq_length=4, video_seq_length=40,
    )
    config.save_pretrained(out_dir)
    write_safetensors(
        os.path.join(out_dir, "model.safetensors"),
        _renamed(_f32_gqa_state(), model_prefix, head_name),
        metadata={"format": "pt"},
    )
    model, info = VideoLlavaForConditionalGeneration.from_pretrained(
        out_dir, dtype=torch.float32, attn_implementation="eager", output_loading_info=True
    )
    llm_missing = [k for k in info["missing_keys"] if "tower" not in k and "multi_modal_projector" not in k]
    if llm_missing or info["unexpected_keys"]:
        raise RuntimeError(f"{layout}: LLM weights not all loaded: missing {llm_missing}, "
                           f"unexpected {info['unexpected_keys']}")
    if layout == "hf-tf5-names":
        _check_matches_save_original_format_false(model, out_dir)
    ref = {"ids": expected["ids"], **compute_reference(model, expected["ids"], GREEDY_TOKENS)}
    for key in ("logits", "greedy"):
        if not torch.allclose(ref[key].float(), expected[key].float(), atol=1e-5, rtol=0):
            raise RuntimeError(f"{layout}: {key} differ from f32-gqa")
    extra = {
        "weights_dtype": "float32",
        "prompt_seed": read_json(os.path.join(LLAMA_DIR, "f32-gqa", "reference.json"))["prompt_seed"],
        "notes": [
            f"The f32-gqa weights renamed: model.* -> {model_prefix}*, lm_head.weight -> {head_name}.",
            "LLM-only: config.json is a real VideoLlavaConfig (text_config = f32-gqa's config, in the "
            "transformers-5 spelling), but no tower/projector tensors are stored; a loader reads text_config. "
            "image/video_token_index are vocab_size and vocab_size + 1 (outside the vocabulary, never in ids).",
            "Reference recomputed through VideoLlavaForConditionalGeneration.from_pretrained on text ids only; "
            "asserted equal to llama/f32-gqa outputs (atol 1e-5).",
        ],
    }
    _write_reference(out_dir, ref, _reference_json(layout, out_dir, ref, extra))


def _check_matches_save_original_format_false(model, out_dir: str) -> None:
    probe = os.path.join(out_dir, ".probe-save")
    model.save_pretrained(probe, save_original_format=False)
    try:
        saved = {k for k in checkpoint_tensor_names(probe) if "tower" not in k and "projector" not in k}
    finally:
        shutil.rmtree(probe)
    if saved != set(checkpoint_tensor_names(out_dir)):
        raise RuntimeError("hf-tf5-names does not match save_pretrained(save_original_format=False) names")


def generate_all() -> None:
    refs = {spec.name: generate_plain(spec) for spec in SPECS}
    for layout in LAYOUTS:
        generate_renamed(layout, refs["f32-gqa"])
