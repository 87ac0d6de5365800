"""A small LLaMA-style tokenizer trained on synthetic driving sentences.

Layout matches the SentencePiece-converted LLaMA tokenizers that HF ships
(`LlamaTokenizerFast`, legacy=False): ids 0/1/2 = `<unk>`/`<s>`/`</s>`, then the 256
byte-fallback pieces `<0x00>`..`<0xFF>`, then the learned BPE pieces. Pre-tokenizer:
`Metaspace("▁", prepend_scheme="first")` followed by single-digit splitting (LLaMA has
no multi-digit pieces); decoder: `▁`->space, byte fallback, fuse, strip one leading
space; post-processor prepends `<s>`."""

import itertools
import json
import os

from tokenizers import AddedToken, Tokenizer, decoders, models, pre_tokenizers, processors, trainers
from transformers import PreTrainedTokenizerFast

from fixture_io import write_json

SPECIAL_TOKENS = ["<unk>", "<s>", "</s>"]
BYTE_TOKENS = [f"<0x{b:02X}>" for b in range(256)]

_SUBJECTS = ["The car", "The ego car", "The vehicle", "Our car", "The truck ahead"]
_ACTIONS = [
    "slows down", "accelerates", "stops", "turns left", "turns right", "merges into the left lane",
    "drives forward", "is stopped", "changes lanes to the right", "keeps its speed", "backs up",
]
_REASONS = [
    "because the traffic light is red", "because the light turned green", "since traffic is moving",
    "because a pedestrian is crossing the street", "to avoid the parked car", "because the road is clear",
    "as the car in front is braking", "to follow the road", "because of a stop sign", "for a cyclist",
]
_QUESTIONS = [
    "What is the action of ego car?", "Why does the ego car doing this?",
    "Predict the control signal for next frame.",
]


def driving_sentences() -> list[str]:
    """A few hundred deterministic sentences in the style of BDD-X / RAG-Driver prompts."""
    sentences = [f"{s} {a} {r}." for s, a, r in itertools.product(_SUBJECTS, _ACTIONS, _REASONS)]
    for i in range(60):
        speed = [round(((i * 7 + k * 3) % 97) / 7.3, 2) for k in range(7)]
        sentences.append(f"Speed: {speed} Course: {round((i * 13 % 41) - 20.5, 2)}")
    sentences += _QUESTIONS * 5
    sentences.append("USER: The current video records driving scenario: ASSISTANT:")
    return sentences


def build_tokenizer(vocab_size: int) -> Tokenizer:
    """Train BPE on `driving_sentences()` and lay the vocabulary out LLaMA-style."""
    metaspace = pre_tokenizers.Metaspace(replacement="▁", prepend_scheme="first", split=True)
    pre_tokenizer = pre_tokenizers.Sequence([metaspace, pre_tokenizers.Digits(individual_digits=True)])

    learned_size = vocab_size - len(BYTE_TOKENS)  # the trainer also counts the specials
    scratch = Tokenizer(models.BPE(unk_token="<unk>"))
    scratch.pre_tokenizer = pre_tokenizer
    trainer = trainers.BpeTrainer(vocab_size=learned_size, special_tokens=SPECIAL_TOKENS, show_progress=False)
    scratch.train_from_iterator(driving_sentences(), trainer)
    trained = json.loads(scratch.to_str())["model"]
    learned = sorted(
        (tok for tok in trained["vocab"] if tok not in SPECIAL_TOKENS), key=lambda t: trained["vocab"][t]
    )
    if len(SPECIAL_TOKENS) + len(BYTE_TOKENS) + len(learned) != vocab_size:
        raise RuntimeError(f"BPE trainer produced {len(learned)} pieces, expected {learned_size - 3}")
    vocab = {tok: i for i, tok in enumerate(SPECIAL_TOKENS + BYTE_TOKENS + learned)}
    merges = [tuple(m) if isinstance(m, list) else tuple(m.split(" ")) for m in trained["merges"]]

    tok = Tokenizer(models.BPE(vocab=vocab, merges=merges, unk_token="<unk>", byte_fallback=True, fuse_unk=True))
    tok.add_special_tokens([AddedToken(t, special=True, normalized=False) for t in SPECIAL_TOKENS])
    tok.pre_tokenizer = pre_tokenizer
    tok.decoder = decoders.Sequence(
        [decoders.Replace("▁", " "), decoders.ByteFallback(), decoders.Fuse(), decoders.Strip(" ", 1, 0)]
    )
    tok.post_processor = processors.TemplateProcessing(
        single="<s> $A", pair="<s> $A <s> $B", special_tokens=[("<s>", 1)]
    )
    return tok


def save_tokenizer(raw: Tokenizer, out_dir: str) -> PreTrainedTokenizerFast:
    """Write tokenizer.json + tokenizer_config.json; return the HF tokenizer read back from them."""
    path = os.path.join(out_dir, "tokenizer.json")
    raw.save(path)
    write_json(
        os.path.join(out_dir, "tokenizer_config.json"),
        {"tokenizer_class": "PreTrainedTokenizerFast", "bos_token": "<s>", "eos_token": "</s>",
         "unk_token": "<unk>", "model_max_length": 256, "clean_up_tokenization_spaces": False},
    )
    return PreTrainedTokenizerFast(tokenizer_file=path, bos_token="<s>", eos_token="</s>", unk_token="<unk>")


# Strings whose ids/decodes go into reference.json: plain text, BOS handling, `</s>` inside
# text, digits, punctuation, leading/trailing/multiple spaces, newlines, and unicode that
# is not in the vocabulary (byte fallback), including a 4-byte emoji.
TOKENIZER_PROBES = [
    "The car slows down because the traffic light is red.",
    "What is the action of ego car?",
    "Speed: [6.44, 4.79, 12.0] Course: -3.5",
    "first answer</s>USER: next",
    "  two leading spaces, trailing one ",
    "line one\nline two\ttab",
    "Zebra crossing ahead! (42 m) -- naïve café, 速度 🚗",
    "",
]
