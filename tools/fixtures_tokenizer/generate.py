"""Fixtures for the SentencePiece tokenizer tests (tests/tokenizer.rs), run by hand:

    python -m venv /tmp/spmenv && /tmp/spmenv/bin/pip install sentencepiece "transformers<5" tokenizers protobuf
    /tmp/spmenv/bin/python tools/fixtures_tokenizer/generate.py

(transformers 4: version 5 has no sentencepiece-backed slow `LlamaTokenizer`.) The versions
used for the committed files are in expected.json.

Writes under fixtures/tokenizer/:
- spm/: a tiny LLaMA-style SentencePiece BPE `tokenizer.model` (byte fallback, dummy prefix,
  identity normalisation, extra whitespace kept, digits split, as LLaMA's) trained on
  driving text, with a `tokenizer_config.json`;
- json/: the same model converted by transformers to `tokenizer.json` (LlamaTokenizerFast,
  legacy), with its `tokenizer_config.json`;
- unigram/: a tiny Unigram `tokenizer.model`, which the engine refuses;
- expected.json: for each probe string the ids of the slow `LlamaTokenizer` (sentencepiece,
  what the original checkpoints used) with BOS, its decode (skip_special_tokens=True), and
  the fast tokenizer's ids and decode where they differ from the slow ones (the decodes do
  where a text starts with a space: the slow tokenizer strips two leading spaces).
Deterministic: sentencepiece trains single-threaded on a fixed corpus."""

import io
import json
import os
import shutil

import sentencepiece as spm
import tokenizers
import transformers
from transformers import LlamaTokenizer, LlamaTokenizerFast

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "fixtures", "tokenizer")

SYSTEM = (
    "A chat between a curious user and an artificial intelligence assistant designed for autonomous driving. "
    "The assistant gives helpful, detailed, and polite answers to the user's questions including driving "
    "action justification and control signal."
)
QUESTIONS = [
    "What is the action of ego car?",
    "Why does the ego car doing this?",
    "Predict the control signal for next frame.",
]
SUBJECTS = ["The car", "The ego car", "The vehicle", "Our car", "The truck ahead"]
ACTIONS = ["slows down", "accelerates", "stops", "turns left", "turns right", "merges into the left lane",
           "drives forward", "is stopped", "changes lanes to the right", "keeps its speed"]
REASONS = ["because the traffic light is red", "because the light turned green", "since traffic is moving",
           "because a pedestrian is crossing the street", "to avoid the parked car", "because the road is clear",
           "as the car in front is braking", "because of a stop sign"]


def series(seed: int) -> list[float]:
    return [round(((seed * 7 + k * 3) % 97) / 7.3, 2) for k in range(7)]


def context(seed: int) -> str:
    return (
        "<video>\nThe current video records driving scenario: "
        f"Speed: {series(seed)}\nCurvature: {series(seed + 3)}\nAcceleration: {series(seed + 5)}\n"
        f"Course: {series(seed + 11)}\n"
    )


def sentence(i: int) -> str:
    return f"{SUBJECTS[i % 5]} {ACTIONS[i % 10]} {REASONS[i % 8]}."


def prompt(seed: int, k: int) -> str:
    """A RAG-Driver conversation (crates/ragdrive-data/src/prompt.rs, docs/prompt.md)."""
    icl = ""
    if k:
        icl = "Here are also some historical driving experience and corresponding question answering for your reference:"
        for i in range(k):
            sample = (f"Human: {context(seed + i)}\n{QUESTIONS[0]}\nAssistant: {sentence(seed + i)}\n\n"
                      f"Human: {QUESTIONS[1]}\nAssistant: {sentence(seed + i + 3)}\n\n")
            icl += f"Experience {i + 1}:{sample}\n"
        icl += "*" * 60 + "\n"
    first = f"{icl}{context(seed)}{QUESTIONS[0]}"
    speed = series(seed)
    return (f"{SYSTEM} USER: {first} ASSISTANT: {sentence(seed)}</s>USER: {QUESTIONS[1]} ASSISTANT: "
            f"{sentence(seed + 1)}</s>USER: {QUESTIONS[2]} ASSISTANT: Speed: {speed[-1]} Course: {series(seed + 11)[-1]}")


def corpus() -> list[str]:
    lines = [sentence(i) for i in range(400)]
    lines += [prompt(s, s % 3) for s in range(30)]
    lines += [SYSTEM] + QUESTIONS * 5
    return lines


def probes() -> list[str]:
    out = ["", " ", "  ", "\t", "\n", " \n ", "a", "A", "car", " car", "car ", "  car  ", "The car."]
    out += [sentence(i) for i in range(0, 80, 3)]
    out += [prompt(s, k) for s, k in [(0, 0), (1, 1), (2, 2), (5, 3)]]
    out += [context(s) for s in range(6)]
    out += [f"Speed: {series(s)} Course: {round(s * 1.37 - 9.5, 2)}" for s in range(20)]
    out += ["0", "12", "123456789", "-0.11", "3.14159", "1e-5", "2026-12-16", "100%", "$9.99", "1,000,000"]
    out += ["two  spaces", "three   spaces", "tab\tseparated\tvalues", "line\nbreak", "\n\nleading newlines",
            "trailing newline\n", "  leading spaces", "trailing spaces   ", "mixed \t\n whitespace", "\r\n",
            "a\u00a0b", "\u3000full width space"]
    out += ["自动驾驶汽车正在减速。", "車が左に曲がります", "자동차가 멈춥니다", "前方有行人", "Ünïcödé ñ café",
            "Ελληνικά", "русский текст", "عربى", "हिन्दी", "👍", "🚗💨 fast", "🚦 red light 🛑", "a🙂b",
            "👩‍👩‍👧", "\u0000", "\u00ff\u0100"]
    out += ["</s>", "<s>", "<unk>", "first answer</s>USER: next", "a</s>b", "a </s> b", "</s></s>",
            "<s>The car stops.</s>", "x<unk>y", "< /s>", "</s", "<video>", "USER:", "ASSISTANT:",
            "Experience 1:", "*" * 60, "▁", "▁car", "<0x41>"]
    out += [f"{SUBJECTS[i % 5].upper()} {ACTIONS[i % 10]}!" for i in range(10)]
    out += [f"{sentence(i)}  {sentence(i + 1)}\n{QUESTIONS[i % 3]}" for i in range(20)]
    out += [" ".join(QUESTIONS[: i % 3 + 1]) + " " * (i % 4) for i in range(20)]
    seen, unique = set(), []
    for s in out:
        if s not in seen:
            seen.add(s)
            unique.append(s)
    return unique


def train(model_type: str, vocab_size: int) -> bytes:
    model = io.BytesIO()
    spm.SentencePieceTrainer.train(
        sentence_iterator=iter(corpus()), model_writer=model, model_type=model_type, vocab_size=vocab_size,
        byte_fallback=True, split_digits=True, add_dummy_prefix=True, remove_extra_whitespaces=False,
        normalization_rule_name="identity", allow_whitespace_only_pieces=True, character_coverage=1.0,
        unk_id=0, bos_id=1, eos_id=2, pad_id=-1, num_threads=1, hard_vocab_limit=False, minloglevel=2,
    )
    return model.getvalue()


def write_json(path: str, value) -> None:
    """Pretty JSON, except that a list of objects has one object per line."""
    def dumps(v, depth):
        if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            pad = " " * (depth + 1)
            return "[\n" + ",\n".join(pad + json.dumps(x, ensure_ascii=False) for x in v) + "\n" + " " * depth + "]"
        if isinstance(v, dict):
            pad = " " * (depth + 1)
            items = (f"{pad}{json.dumps(k)}: {dumps(x, depth + 1)}" for k, x in v.items())
            return "{\n" + ",\n".join(items) + "\n" + " " * depth + "}"
        return json.dumps(v, ensure_ascii=False)

    with open(path, "w", encoding="utf-8") as f:
        f.write(dumps(value, 0) + "\n")


def main() -> None:
    shutil.rmtree(ROOT, ignore_errors=True)
    spm_dir, json_dir, unigram_dir = (os.path.join(ROOT, d) for d in ("spm", "json", "unigram"))
    for d in (spm_dir, json_dir, unigram_dir):
        os.makedirs(d)
    config = {"tokenizer_class": "LlamaTokenizer", "add_bos_token": True, "add_eos_token": False,
              "bos_token": "<s>", "eos_token": "</s>", "unk_token": "<unk>", "legacy": True,
              "clean_up_tokenization_spaces": False}
    model_path = os.path.join(spm_dir, "tokenizer.model")
    with open(model_path, "wb") as f:
        f.write(train("bpe", 400))
    write_json(os.path.join(spm_dir, "tokenizer_config.json"), config)
    with open(os.path.join(unigram_dir, "tokenizer.model"), "wb") as f:
        f.write(train("unigram", 400))

    slow = LlamaTokenizer(vocab_file=model_path, legacy=True)
    # add_prefix_space given: left out, LlamaTokenizerFast hands None to the converter, which
    # then drops the dummy prefix that the slow tokenizer (and the hub's converted files) have.
    fast = LlamaTokenizerFast(vocab_file=model_path, legacy=True, add_prefix_space=True, from_slow=True)
    fast.backend_tokenizer.save(os.path.join(json_dir, "tokenizer.json"))
    write_json(os.path.join(json_dir, "tokenizer_config.json"), {**config, "tokenizer_class": "LlamaTokenizerFast"})

    cases, disagree = [], 0
    for text in probes():
        ids = slow.encode(text)
        case = {"text": text, "ids": ids, "decoded": slow.decode(ids, skip_special_tokens=True)}
        fast_ids = fast.encode(text)
        fast_decoded = fast.decode(fast_ids, skip_special_tokens=True)
        if fast_ids != ids:
            case["fast_ids"] = fast_ids
        if fast_decoded != case["decoded"]:
            case["fast_decoded"] = fast_decoded
        disagree += fast_ids != ids or fast_decoded != case["decoded"]
        cases.append(case)
    write_json(os.path.join(ROOT, "expected.json"), {
        "versions": {"sentencepiece": spm.__version__, "transformers": transformers.__version__,
                     "tokenizers": tokenizers.__version__},
        "vocab_size": slow.vocab_size,
        "fast_disagreements": disagree,
        "cases": cases,
    })
    print(f"{len(cases)} probes, {disagree} where the fast tokenizer's ids or decode differ from the slow one's")


if __name__ == "__main__":
    main()
