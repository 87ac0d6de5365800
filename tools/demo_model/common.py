"""Shared pieces of the demo model: architecture, data, tokenizer, token layout.

Imported by train.py and verify.py. Everything here is deterministic given its inputs.
"""

import importlib.util
import json
import sys
import types
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from torch import nn

import prompt

# ---------------------------------------------------------------- architecture ----------

NUM_FRAMES = 8
IMAGE_SIZE = 64
PATCH = 16
GRID = IMAGE_SIZE // PATCH  # 4
POOL = 2  # the engine's default video-token budget: drop CLS, 2x2 average pooling
ROWS_PER_FRAME = (GRID // POOL) ** 2  # 4
ROWS_PER_VIDEO = NUM_FRAMES * ROWS_PER_FRAME  # 32
FEATURE_LAYER = -2

VISION_CONFIG = {
    "hidden_size": 128,
    "intermediate_size": 512,
    "num_hidden_layers": 3,
    "num_attention_heads": 4,
    "num_channels": 3,
    "image_size": IMAGE_SIZE,
    "patch_size": PATCH,
    "hidden_act": "gelu",
    "layer_norm_eps": 1e-5,
    "attention_dropout": 0.0,
    "projection_dim": 128,
    "add_time_attn": True,
    "num_frames": NUM_FRAMES,
    "force_patch_dropout": 0.0,
    "lora_r": 0,
}
# LanguageBindVideo always builds a text tower; only the vision tower is exported.
TEXT_CONFIG = {
    "hidden_size": 16,
    "intermediate_size": 32,
    "num_hidden_layers": 1,
    "num_attention_heads": 2,
    "vocab_size": 64,
    "max_position_embeddings": 8,
    "hidden_act": "gelu",
}

LLM_CONFIG = {
    "hidden_size": 256,
    "intermediate_size": 704,
    "num_hidden_layers": 4,
    "num_attention_heads": 4,
    "num_key_value_heads": 4,
    "max_position_embeddings": 1024,
    "rope_theta": 10000.0,
    "rms_norm_eps": 1e-5,
    "hidden_act": "silu",
    "tie_word_embeddings": False,
    "bos_token_id": 1,
    "eos_token_id": 2,
    "pad_token_id": 0,
}

CLIP_MEAN = np.array([0.48145466, 0.4578275, 0.40821073], dtype=np.float32)
CLIP_STD = np.array([0.26862954, 0.26130258, 0.27577711], dtype=np.float32)

BOS, EOS = 1, 2


def import_languagebind():
    """`languagebind.video.*` without the package __init__ (it needs torchvision), as
    tools/fixtures_vision/generate_video_tower.py does."""
    if "languagebind.video.modeling_video" not in sys.modules:
        spec = importlib.util.find_spec("languagebind")
        if spec is None or not spec.submodule_search_locations:
            sys.exit("languagebind is not installed: run tools/fixtures_vision/setup_env.sh")
        stub = types.ModuleType("languagebind")
        stub.__path__ = list(spec.submodule_search_locations)
        sys.modules["languagebind"] = stub
    from languagebind.video.configuration_video import CLIPVisionConfig, LanguageBindVideoConfig
    from languagebind.video.modeling_video import CLIPVisionModel

    return CLIPVisionConfig, LanguageBindVideoConfig, CLIPVisionModel


def llama_config(vocab_size):
    from transformers import LlamaConfig

    return LlamaConfig(vocab_size=vocab_size, attn_implementation="sdpa", **LLM_CONFIG)


class DemoModel(nn.Module):
    """LanguageBind video tower + mlp2x_gelu projector + LLaMA, as the engine runs them."""

    def __init__(self, vocab_size):
        super().__init__()
        from transformers import LlamaForCausalLM

        CLIPVisionConfig, _, CLIPVisionModel = import_languagebind()
        self.tower = CLIPVisionModel(CLIPVisionConfig(**VISION_CONFIG))
        width, hidden = VISION_CONFIG["hidden_size"], LLM_CONFIG["hidden_size"]
        # mlp2x_gelu: Linear -> GELU (erf) -> Linear; indices 0 and 2 as in Video-LLaVA.
        self.mm_projector = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, hidden))
        self.llm = LlamaForCausalLM(llama_config(vocab_size))

    def tower_features(self, pixels):
        """pixels [V, T, 3, S, S] -> hidden_states[-2] [V*T, 1+grid^2, width].

        Runs the reference modules of CLIPVisionTransformer in its own order (embeddings,
        patch dropout (identity), pre_layrnorm, encoder layers) but stops after the layer
        that gives hidden_states[-2]; verify.py checks it equals the full forward's."""
        vm = self.tower.vision_model
        v, t = pixels.shape[:2]
        x = pixels.reshape(v * t, *pixels.shape[2:])
        h = vm.pre_layrnorm(vm.embeddings(x))
        n_run = len(vm.encoder.layers) + 1 + FEATURE_LAYER  # layers whose output is hidden_states[-2]
        for layer in vm.encoder.layers[:n_run]:
            h = layer(h, None, None)[0]
        return h

    def video_rows_from_hidden(self, hidden, videos):
        """[V*T, 1+g*g, D] -> [V, T*(g/p)^2, D]: CLS dropped, p x p average pooling of the
        patch grid (row-major windows), frames in order: the engine's default budget."""
        d = hidden.shape[-1]
        patches = hidden[:, 1:, :].reshape(-1, GRID, GRID, d).permute(0, 3, 1, 2)
        pooled = F.avg_pool2d(patches, POOL)  # [V*T, D, g/p, g/p]
        rows = pooled.permute(0, 2, 3, 1).reshape(videos, -1, d)
        return rows

    def video_rows(self, pixels):
        """pixels [V, T, 3, S, S] -> projected LLM rows [V, 32, llm_hidden]."""
        hidden = self.tower_features(pixels)
        return self.mm_projector(self.video_rows_from_hidden(hidden, pixels.shape[0]))

    def embed(self, ids, video_index, rows):
        """ids [B, N] (video positions hold any valid id), video_index [B, N] (-1 = text,
        else row index into rows.reshape(-1, H)) -> inputs_embeds [B, N, H]."""
        tok = self.llm.model.embed_tokens(ids)
        flat = rows.reshape(-1, rows.shape[-1])
        vid = flat[video_index.clamp(min=0)]
        return torch.where((video_index >= 0).unsqueeze(-1), vid, tok)


# ---------------------------------------------------------------- data ------------------


def read_manifest(path):
    path = Path(path)
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    for r in rows:
        r["frame_paths"] = [str(path.parent / f) for f in r["frames"]]
    return rows


def load_pixels(frame_paths):
    """Frames -> [T, 3, S, S] float32, (v / 255 - mean) / std in float32 as ragdrive-data
    computes it (the frames are rendered at S, so scale + centre crop is the identity)."""
    frames = []
    for p in frame_paths:
        a = np.asarray(Image.open(p).convert("RGB"), dtype=np.uint8)
        if a.shape != (IMAGE_SIZE, IMAGE_SIZE, 3):
            raise ValueError(f"{p}: {a.shape}, expected {IMAGE_SIZE}x{IMAGE_SIZE} RGB")
        frames.append(a)
    if len(frames) != NUM_FRAMES:
        raise ValueError(f"{len(frames)} frames, expected {NUM_FRAMES}")
    x = np.stack(frames).astype(np.float32)  # [T, S, S, 3]
    x = (x / np.float32(255.0) - CLIP_MEAN) / CLIP_STD
    return torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))


def tfidf_top(rows, k=5):
    """RAG-Driver's similarity (TfidfVectorizer defaults on action + " " + justification,
    cosine, diagonal zeroed); per clip the k most similar others (stable order)."""
    from sklearn.feature_extraction.text import TfidfVectorizer
    from sklearn.metrics.pairwise import cosine_similarity

    docs = [r["action"] + " " + r["justification"] for r in rows]
    sim = cosine_similarity(TfidfVectorizer().fit_transform(docs))
    np.fill_diagonal(sim, 0)
    top = []
    for i in range(len(rows)):
        order = [int(j) for j in np.argsort(-sim[i], kind="stable") if j != i]
        top.append(order[:k])
    return top


def conversation(query, examples):
    return prompt.Conversation(query["signals"], [(e["signals"], e["action"], e["justification"]) for e in examples])


def answers_of(row):
    return [row["action"], row["justification"], prompt.control_answer(row["signals"])]


# ---------------------------------------------------------------- tokenizer -------------

SPECIALS = ["<unk>", "<s>", "</s>"]


def build_tokenizer(corpus, vocab_size):
    """Byte-level BPE, LLaMA-like specials (<unk>=0, <s>=1, </s>=2), digits split one by
    one, BOS by a TemplateProcessing post-processor."""
    from tokenizers import AddedToken, Tokenizer, decoders, models, pre_tokenizers, processors, trainers

    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.Sequence(
        [pre_tokenizers.Digits(individual_digits=True), pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=True)]
    )
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size,
        special_tokens=SPECIALS,
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    tok.train_from_iterator(corpus, trainer)
    tok.add_special_tokens([AddedToken(t, special=True, normalized=False) for t in SPECIALS])
    tok.post_processor = processors.TemplateProcessing(
        single="<s> $A", pair="<s> $A <s> $B", special_tokens=[("<s>", BOS)]
    )
    for i, t in enumerate(SPECIALS):
        assert tok.token_to_id(t) == i, (t, tok.token_to_id(t))
    return tok


def enc(tok, text, bos=False):
    return tok.encode(text, add_special_tokens=bos).ids


# ---------------------------------------------------------------- token layout ----------


def layout(tok, query, examples, answers=None):
    """The token layout of the Rust scheduler (see README.md "Token layout").

    Returns (ids, video_slot, labels, prefix_len): `video_slot[i]` = -1 for text, else
    v * ROWS_PER_VIDEO + r for row r of video v (v = example 0, example 1, ..., query);
    `labels[i]` = ids[i] on answer tokens and their </s>, else -100. With answers=None only
    turn 0's prefix is laid out (for generation)."""
    conv = conversation(query, examples)
    pieces = conv.turn_prefix(0).split(prompt.VIDEO_MARKER)
    assert len(pieces) == conv.num_videos + 1
    ids, slot, labels = [], [], []

    def text(t, bos=False, supervised=False):
        e = enc(tok, t, bos)
        ids.extend(e)
        slot.extend([-1] * len(e))
        labels.extend(e if supervised else [-100] * len(e))

    def eos(supervised):
        ids.append(EOS)
        slot.append(-1)
        labels.append(EOS if supervised else -100)

    text(pieces[0], bos=True)
    for v, piece in enumerate(pieces[1:]):
        ids.extend([0] * ROWS_PER_VIDEO)
        slot.extend(range(v * ROWS_PER_VIDEO, (v + 1) * ROWS_PER_VIDEO))
        labels.extend([-100] * ROWS_PER_VIDEO)
        text(piece)
    prefix_len = len(ids)
    if answers is not None:
        for turn, answer in enumerate(answers):
            if turn > 0:
                text(f"USER: {prompt.QUESTIONS[turn]} ASSISTANT:")
            text(" " + answer, supervised=True)
            eos(True)
    return ids, slot, labels, prefix_len


def turn_text(turn):
    """Text encoded (without BOS) after the generated </s> of turn-1."""
    return f"USER: {prompt.QUESTIONS[turn]} ASSISTANT:"
