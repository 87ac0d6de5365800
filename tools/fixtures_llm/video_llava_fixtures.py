"""Part B: a tiny random `VideoLlavaForConditionalGeneration` saved by transformers
(`fixtures/video_llava/hf/`) and the same weights in the original Video-LLaVA layout
(`fixtures/video_llava/original/`), with reference outputs.

The original-layout outputs are recomputed without the VideoLlava class (CLIPVisionModel
from `original/video_tower/`, the projector by hand from `model.mm_projector.0/.2`,
LlamaForCausalLM on spliced input embeddings) and asserted equal to the HF ones."""

import os

import safetensors.torch
import torch
import torch.nn.functional as F
from transformers import (
    CLIPVisionConfig,
    CLIPVisionModel,
    LlamaConfig,
    LlamaForCausalLM,
    PreTrainedTokenizerFast,
    VideoLlavaConfig,
    VideoLlavaForConditionalGeneration,
)
from tokenizers import AddedToken

from driving_tokenizer import build_tokenizer, save_tokenizer
from fixture_io import (
    FIXTURES,
    checkpoint_tensor_names,
    fresh_dir,
    greedy_margins,
    init_weights,
    seed_everything,
    tensor_index,
    versions,
    write_json,
    write_safetensors,
)
from reference_outputs import BOS, EOS, PAD, UnusablePrompt, compute_reference, usability_rule

VIDEO_LLAVA_DIR = os.path.join(FIXTURES, "video_llava")
SEED = 2001
PIXEL_ATTEMPTS = 50  # pixel seeds tried until the greedy reference is usable
BASE_VOCAB = 400  # the driving tokenizer of part A
IMAGE_TOKEN, VIDEO_TOKEN = "<image>", "<video>"
IMAGE_TOKEN_ID, VIDEO_TOKEN_ID = BASE_VOCAB, BASE_VOCAB + 1
NUM_FRAMES = 8
GREEDY_TOKENS = 16
VISION_FEATURE_LAYER = -2
PROMPT = f"USER: {VIDEO_TOKEN} What is the action of ego car? ASSISTANT:"

VISION = dict(hidden_size=32, intermediate_size=37, num_hidden_layers=3, num_attention_heads=4, image_size=28,
              patch_size=14, hidden_act="quick_gelu", layer_norm_eps=1e-5)
TOKENS_PER_FRAME = (VISION["image_size"] // VISION["patch_size"]) ** 2 + 1  # patches + CLS
VIDEO_SEQ_LEN = NUM_FRAMES * TOKENS_PER_FRAME
TEXT = dict(vocab_size=BASE_VOCAB + 2, hidden_size=64, intermediate_size=100, num_hidden_layers=2,
            num_attention_heads=4, num_key_value_heads=4, rms_norm_eps=1e-5, max_position_embeddings=256,
            rope_parameters={"rope_type": "default", "rope_theta": 10000.0}, tie_word_embeddings=False,
            bos_token_id=BOS, eos_token_id=EOS)


def _config() -> VideoLlavaConfig:
    return VideoLlavaConfig(
        vision_config=CLIPVisionConfig(**VISION), text_config=LlamaConfig(**TEXT),
        image_token_index=IMAGE_TOKEN_ID, video_token_index=VIDEO_TOKEN_ID, projector_hidden_act="gelu",
        vision_feature_layer=VISION_FEATURE_LAYER, vision_feature_select_strategy="default",
        image_seq_length=TOKENS_PER_FRAME - 1, video_seq_length=VIDEO_SEQ_LEN,
    )


def _write_tokenizer(out_dir: str, with_media_tokens: bool) -> PreTrainedTokenizerFast:
    """Part A's tokenizer; the HF layout adds `<image>`/`<video>` as special tokens 400/401
    (as the *-hf port does at 32000/32001), the original layout has no such tokens."""
    raw = build_tokenizer(BASE_VOCAB)
    if with_media_tokens:
        raw.add_special_tokens([AddedToken(t, special=True, normalized=False) for t in (IMAGE_TOKEN, VIDEO_TOKEN)])
        if raw.token_to_id(VIDEO_TOKEN) != VIDEO_TOKEN_ID or raw.token_to_id(IMAGE_TOKEN) != IMAGE_TOKEN_ID:
            raise RuntimeError("media tokens did not get ids 400/401")
    return save_tokenizer(raw, out_dir)


def _hf_prompt_ids(tokenizer) -> torch.Tensor:
    """VideoLlavaProcessor.replace_video_token: `<video>` -> frames x (patches + 1) copies."""
    expanded = PROMPT.replace(VIDEO_TOKEN, VIDEO_TOKEN * VIDEO_SEQ_LEN)
    ids = torch.tensor(tokenizer(expanded).input_ids, dtype=torch.int64)
    if int((ids == VIDEO_TOKEN_ID).sum()) != VIDEO_SEQ_LEN:
        raise RuntimeError("expanded prompt does not hold one video token per feature row")
    return ids


@torch.no_grad()
def _video_tower_reference(model, pixels: torch.Tensor) -> dict:
    """hidden_states[-2] of the video tower for all 8 frames (CLS kept), checked against a
    by-hand walk embeddings -> pre_layrnorm -> encoder layers 0..L-2; the per-frame pooled
    output post_layernorm(last layer CLS); and the projector rows VideoLlava splices."""
    tower = model.model.video_tower
    frames = pixels.reshape(-1, *pixels.shape[2:])
    out = tower(frames, output_hidden_states=True)
    hidden = out.hidden_states[VISION_FEATURE_LAYER]
    walk = tower.pre_layrnorm(tower.embeddings(frames))
    for layer in tower.encoder.layers[: len(tower.encoder.layers) + VISION_FEATURE_LAYER + 1]:
        walk = layer(walk, attention_mask=None)
        walk = walk[0] if isinstance(walk, tuple) else walk
    if not torch.allclose(walk, hidden, atol=1e-5, rtol=0):
        raise RuntimeError("hidden_states[-2] is not the output of encoder layer L-1 before post_layernorm")
    projected = model.model.get_video_features(pixel_values_videos=pixels).pooler_output
    projected = projected.reshape(-1, projected.shape[-1])
    by_hand = model.model.multi_modal_projector(hidden.reshape(-1, hidden.shape[-1]))
    if not torch.allclose(projected, by_hand, atol=1e-6, rtol=0):
        raise RuntimeError("get_video_features is not projector(hidden_states[-2]) over all tokens")
    return {"video_hidden": hidden, "video_pooled": out.pooler_output, "projected": projected}


def _reference_for_first_usable_pixels(model, ids: torch.Tensor) -> tuple[dict, int]:
    for attempt in range(PIXEL_ATTEMPTS):
        gen = torch.Generator().manual_seed(SEED + 100 + attempt)
        pixels = torch.randn((1, NUM_FRAMES, 3, VISION["image_size"], VISION["image_size"]), generator=gen)
        try:
            ref = compute_reference(model, ids, GREEDY_TOKENS, pixel_values_videos=pixels)
        except UnusablePrompt:
            continue
        return {"ids": ids, "pixel_values_videos": pixels, **_video_tower_reference(model, pixels), **ref}, \
            SEED + 100 + attempt
    raise RuntimeError(f"no usable pixel seed among {PIXEL_ATTEMPTS}")


def _behaviour_notes() -> list[str]:
    return [
        f"Videos keep CLS: transformers {versions()['transformers']} VideoLlavaModel.get_video_features "
        "ignores vision_feature_select_strategy (it only crops CLS for images, strategy 'default'); "
        f"each frame gives {TOKENS_PER_FRAME} rows, the video {VIDEO_SEQ_LEN} = video_seq_length, and "
        "VideoLlavaProcessor expands '<video>' into frames x (patches + 1) video tokens.",
        "Rows are spliced frame-major (frame 0 tokens 0..4, frame 1 ...) by masked_scatter into the positions "
        "of video_token_index in order.",
        "vision_feature_layer -2 = hidden_states[-2] of the CLIP tower: hidden_states[0] is pre_layrnorm(embeddings), "
        "hidden_states[i] the output of encoder layer i, so [-2] is the output of layer L-1 (layer index 1 of 0..2) "
        "without post_layernorm (checked by hand in the generator).",
        "CLIP tower: patch conv without bias, CLS = class_embedding, learned position embeddings for positions 0..4, "
        "pre_layrnorm, pre-LN blocks, attention scale head_dim^-0.5 (head_dim 8), MLP act quick_gelu "
        "x*sigmoid(1.702x), LayerNorm eps 1e-5.",
        "Projector: linear_1 (32->64, bias) -> GELU (exact erf, ACT2FN['gelu']) -> linear_2 (64->64, bias).",
        "The LLM is LlamaForCausalLM math: RMSNorm in f32, SwiGLU, rotate-half RoPE theta 10000, no biases.",
        "video_pooled = the tower's pooler_output: post_layernorm(CLS of the LAST layer) per frame; VideoLlava does "
        "not use it (a candidate for the retrieval video embedding, docs/retrieval.md).",
        "image_tower is stored (the architecture has it) but unused for video inputs.",
    ]


def generate_hf() -> dict:
    out_dir = fresh_dir(os.path.join(VIDEO_LLAVA_DIR, "hf"))
    model = VideoLlavaForConditionalGeneration(_config())
    init_weights(model, seed_everything(SEED))
    model.generation_config.pad_token_id = PAD
    model.save_pretrained(out_dir)
    tokenizer = _write_tokenizer(out_dir, with_media_tokens=True)
    model = VideoLlavaForConditionalGeneration.from_pretrained(out_dir, dtype=torch.float32,
                                                               attn_implementation="eager")
    ref, pixel_seed = _reference_for_first_usable_pixels(model, _hf_prompt_ids(tokenizer))
    ref = {k: v.contiguous() for k, v in ref.items()}
    write_safetensors(os.path.join(out_dir, "reference.safetensors"), ref)
    write_safetensors(os.path.join(out_dir, "ids_file.safetensors"), {"ids": ref["ids"]})
    write_json(os.path.join(out_dir, "reference.json"), {
        "fixture": "video_llava/hf",
        "generator": "tools/fixtures_llm/generate.py",
        "versions": versions(),
        "reference_compute": "VideoLlavaForConditionalGeneration.from_pretrained(this dir, dtype=float32, "
                             "attn_implementation='eager') on CPU; weights stored as f32.",
        "prompt_text": PROMPT,
        "prompt": f"ids = tokenizer(prompt_text with '{VIDEO_TOKEN}' replaced by {VIDEO_SEQ_LEN} x '{VIDEO_TOKEN}') "
                  f"with BOS, as VideoLlavaProcessor does; video_token_index {VIDEO_TOKEN_ID}, image_token_index "
                  f"{IMAGE_TOKEN_ID}",
        "pixel_values_videos": f"N(0, 1) from torch.Generator().manual_seed(pixel_seed), shape "
                               f"[1, {NUM_FRAMES}, 3, 28, 28], already 'preprocessed' (no normalisation applied)",
        "pixel_seed": pixel_seed,
        "video_token_positions": [int(i) for i in torch.nonzero(ref["ids"] == VIDEO_TOKEN_ID).flatten()[[0, -1]]],
        "greedy": {
            "call": f"generate(ids, pixel_values_videos=..., do_sample=False, max_new_tokens={GREEDY_TOKENS}, "
                    f"eos_token_id={EOS})",
            "eos_token_id": EOS, "eos_produced": False, "length": GREEDY_TOKENS,
            "usability_rule": usability_rule(),
            "min_margin": round(float(ref["greedy_margins"].min()), 5),
        },
        "logits_min_argmax_margin": round(float(greedy_margins(ref["logits"]).min()), 5),
        "behaviour": _behaviour_notes(),
        "saved_tensor_names_note": (
            "transformers 5 save_pretrained (save_original_format=True, the default) writes language_model.model.*, "
            "language_model.lm_head.weight, multi_modal_projector.*, and the towers as video_tower.* / image_tower.* "
            "WITHOUT the 'vision_model.' infix that the published LanguageBind/Video-LLaVA-7B-hf files have "
            "(video_tower.vision_model.*); transformers 5 loads both (PrefixChange 'vision_model'). A loader must "
            "accept video_tower.vision_model.X and video_tower.X alike."),
        "reference_tensors": tensor_index(ref),
        "checkpoint_tensors": checkpoint_tensor_names(out_dir),
    })
    return ref


# --- original Video-LLaVA layout -------------------------------------------------------------


def _original_tensors(hf_state: dict) -> tuple[dict, dict]:
    """HF file names -> (LlavaLlamaForCausalLM checkpoint, LanguageBind-style tower)."""
    llm, tower = {}, {}
    projector = {"multi_modal_projector.linear_1.": "model.mm_projector.0.",
                 "multi_modal_projector.linear_2.": "model.mm_projector.2."}
    for name, tensor in hf_state.items():
        if name.startswith("language_model.model."):
            llm["model." + name.removeprefix("language_model.model.")] = tensor
        elif name == "language_model.lm_head.weight":
            llm["lm_head.weight"] = tensor
        elif name.startswith("multi_modal_projector."):
            prefix = next(p for p in projector if name.startswith(p))
            llm[projector[prefix] + name.removeprefix(prefix)] = tensor
        elif name.startswith("video_tower."):
            tower["vision_model." + name.removeprefix("video_tower.")] = tensor
        elif not name.startswith("image_tower."):
            raise ValueError(f"unexpected tensor {name} in the HF checkpoint")
    return llm, tower


def _original_config() -> dict:
    """Field set of Video-LLaVA's LlavaConfig (a LlamaConfig plus mm_* fields) as its
    checkpoints store it, in the transformers-4 spelling."""
    text = {k: v for k, v in TEXT.items() if k != "rope_parameters"}
    return dict(sorted({
        "architectures": ["LlavaLlamaForCausalLM"], "model_type": "llava", **text,
        "rope_theta": TEXT["rope_parameters"]["rope_theta"], "rope_scaling": None, "hidden_act": "silu",
        "pad_token_id": PAD, "torch_dtype": "float32", "use_cache": True,
        "mm_video_tower": "video_tower", "mm_image_tower": None, "mm_hidden_size": VISION["hidden_size"],
        "mm_projector_type": "mlp2x_gelu", "mm_vision_select_layer": VISION_FEATURE_LAYER,
        "mm_vision_select_feature": "patch", "mm_use_im_start_end": False, "mm_use_im_patch_token": False,
        "image_aspect_ratio": "pad", "use_mm_proj": True, "tune_mm_mlp_adapter": False,
        "freeze_mm_mlp_adapter": False,
    }.items()))


def _tower_config() -> dict:
    cfg = CLIPVisionConfig(**VISION).to_dict()
    cfg.update({"architectures": ["CLIPVisionModel"], "num_frames": NUM_FRAMES, "add_time_attn": False})
    return dict(sorted(cfg.items()))


@torch.no_grad()
def _original_outputs(out_dir: str, piece_ids: list[torch.Tensor], pixels: torch.Tensor) -> dict:
    """Original-style pipeline without the VideoLlava class."""
    tower = CLIPVisionModel.from_pretrained(os.path.join(out_dir, "video_tower"), dtype=torch.float32,
                                            attn_implementation="eager").eval()
    state = safetensors.torch.load_file(os.path.join(out_dir, "model.safetensors"))
    llm = LlamaForCausalLM(LlamaConfig(**TEXT)).eval()
    missing, unexpected = llm.load_state_dict(state, strict=False)
    if missing or sorted(unexpected) != sorted(k for k in state if k.startswith("model.mm_projector.")):
        raise RuntimeError(f"original layout did not load: missing {missing}, unexpected {unexpected}")
    hidden = tower(pixels[0], output_hidden_states=True).hidden_states[VISION_FEATURE_LAYER]
    rows = hidden.reshape(-1, hidden.shape[-1])  # every token of every frame, CLS included
    rows = F.linear(rows, state["model.mm_projector.0.weight"], state["model.mm_projector.0.bias"])
    rows = F.linear(F.gelu(rows), state["model.mm_projector.2.weight"], state["model.mm_projector.2.bias"])
    embed = llm.get_input_embeddings()
    embeds = torch.cat([embed(piece_ids[0]), rows, embed(piece_ids[1])])[None]
    logits = llm(inputs_embeds=embeds).logits[0]
    greedy = llm.generate(inputs_embeds=embeds, attention_mask=torch.ones(embeds.shape[:2], dtype=torch.int64),
                          do_sample=False, max_new_tokens=GREEDY_TOKENS, eos_token_id=EOS, pad_token_id=PAD)[0]
    return {"projected": rows, "logits": logits, "greedy": greedy}


def generate_original(hf_ref: dict) -> None:
    out_dir = fresh_dir(os.path.join(VIDEO_LLAVA_DIR, "original"))
    hf_state = safetensors.torch.load_file(os.path.join(VIDEO_LLAVA_DIR, "hf", "model.safetensors"))
    llm, tower = _original_tensors(hf_state)
    write_safetensors(os.path.join(out_dir, "model.safetensors"), llm, metadata={"format": "pt"})
    write_json(os.path.join(out_dir, "config.json"), _original_config())
    write_safetensors(os.path.join(out_dir, "video_tower", "model.safetensors"), tower, metadata={"format": "pt"})
    write_json(os.path.join(out_dir, "video_tower", "config.json"), _tower_config())
    tokenizer = _write_tokenizer(out_dir, with_media_tokens=False)

    pieces = PROMPT.split(VIDEO_TOKEN)
    piece_ids = [torch.tensor(tokenizer(pieces[0]).input_ids, dtype=torch.int64),
                 torch.tensor(tokenizer(pieces[1], add_special_tokens=False).input_ids, dtype=torch.int64)]
    video = torch.full((VIDEO_SEQ_LEN,), VIDEO_TOKEN_ID, dtype=torch.int64)
    if not torch.equal(torch.cat([piece_ids[0], video, piece_ids[1]]), hf_ref["ids"]):
        raise RuntimeError("piece-wise tokenization differs from the HF expanded prompt; pick another prompt")
    outputs = _original_outputs(out_dir, piece_ids, hf_ref["pixel_values_videos"])
    for key, atol in (("projected", 1e-5), ("logits", 1e-4), ("greedy", 0)):
        if not torch.allclose(outputs[key].float(), hf_ref[key].float(), atol=atol, rtol=0):
            raise RuntimeError(f"original layout {key} differs from the HF layout")

    write_safetensors(os.path.join(out_dir, "reference.safetensors"),
                      {"piece0_ids": piece_ids[0], "piece1_ids": piece_ids[1]})
    write_json(os.path.join(out_dir, "reference.json"), {
        "fixture": "video_llava/original",
        "generator": "tools/fixtures_llm/generate.py",
        "versions": versions(),
        "weights": "exactly the tensors of ../hf/model.safetensors (f32), renamed; image_tower left out",
        "layout": {
            "model.safetensors": "LlavaLlamaForCausalLM: model.embed_tokens, model.layers.N.*, model.norm, lm_head, "
                                 "model.mm_projector.0.{weight,bias} (linear_1), model.mm_projector.2.{weight,bias} "
                                 "(linear_2; index 1 is the GELU)",
            "video_tower/model.safetensors": "LanguageBind-style tower alone: vision_model.{embeddings,pre_layrnorm,"
                                             "encoder.layers.N.*,post_layernorm}; no temporal_* tensors "
                                             "(add_time_attn false: the HF tower is plain CLIP)",
            "config.json": "Video-LLaVA LlavaConfig fields; mm_video_tower is the relative path of the tower dir "
                           "(upstream: 'LanguageBind/LanguageBind_Video_merge'). Upstream ignores "
                           "mm_vision_select_feature for videos (LanguageBindVideoTower.feature_select returns all "
                           "tokens, CLS included); it only applies to images.",
            "vocab": f"{TEXT['vocab_size']} rows kept (ids {IMAGE_TOKEN_ID}/{VIDEO_TOKEN_ID} are the HF port's "
                     "media tokens; the original never embeds them)",
        },
        "prompt_text": PROMPT,
        "prompt": "Split prompt_text on '<video>'; tokenize each piece separately with tokenizer.json (only the first "
                  "piece gets BOS: piece0_ids with add_special_tokens, piece1_ids without); the embedding sequence is "
                  f"embed(piece0_ids) ++ the {VIDEO_SEQ_LEN} projected video rows ++ embed(piece1_ids).",
        "inputs_and_expected_outputs": "../hf/reference.safetensors: pixel_values_videos, video_hidden, projected, "
                                       "logits, greedy. The generator recomputed them through this layout "
                                       "(CLIPVisionModel on video_tower/, projector by hand, LlamaForCausalLM on "
                                       "inputs_embeds) and asserted equality (projected atol 1e-5, logits 1e-4, "
                                       "greedy exact).",
        "piece_ids_equal_hf_split": "asserted: piece0_ids ++ [video_token]*40 ++ piece1_ids == ../hf ids",
        "upstream_video_prompt_note": (
            "Upstream Video-LLaVA inference does not write '<video>': it prepends "
            "' '.join(['<image>'] * num_frames) + '\\n' and tokenizer_image_token replaces each '<image>' "
            "(IMAGE_TOKEN_INDEX -200) with ONE frame's rows, so the 8 frames are separated by the tokens of ' '. "
            "RAG-Driver's prompt text uses '<video>' (docs/prompt.md); this fixture follows that."),
        "reference_tensors": tensor_index({"piece0_ids": piece_ids[0], "piece1_ids": piece_ids[1]}),
        "checkpoint_tensors": checkpoint_tensor_names(out_dir),
        "video_tower_tensors": checkpoint_tensor_names(os.path.join(out_dir, "video_tower")),
    })


def generate_all() -> None:
    generate_original(generate_hf())
