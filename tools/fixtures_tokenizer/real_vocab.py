"""The real LLaMA vocabulary as model-directory tokenizers (tests/tokenizer_real.rs), run by hand:

    python -m venv /tmp/spmenv && /tmp/spmenv/bin/pip install sentencepiece protobuf "transformers<5" tokenizers numpy
    /tmp/spmenv/bin/python tools/fixtures_tokenizer/real_vocab.py LLAMA_CPP_DIR

LLAMA_CPP_DIR is a llama.cpp source tree (MIT). Its `models/ggml-vocab-llama-spm.gguf` holds
LLaMA's SentencePiece vocabulary (32,000 pieces with scores and types, no weights), and
`.gguf.inp` / `.gguf.out` hold test strings (separated by `\\n__ggml_vocab_test__\\n`) and the
ids HF's tokenizer for meta-llama/Llama-2-7b-hf gives them (`encode(text,
add_special_tokens=False)`, one line of space-separated ids per string; llama.cpp's
`convert_hf_to_gguf_update.py` wrote them). Its `gguf-py` reads the GGUF file.

Writes fixtures/tokenizer/llama-real/:
- spm/tokenizer.model: a SentencePiece `ModelProto` rebuilt from the GGUF vocabulary with
  LLaMA's trainer and normalizer settings (BPE, byte fallback, dummy prefix, `▁` escapes,
  identity normalisation, extra whitespace kept, unk/bos/eos ids 0/1/2), and the
  `tokenizer_config.json` transformers' slow `LlamaTokenizer` saves with it;
- hf/tokenizer.json and hf/tokenizer_config.json: that model converted by transformers
  (`LlamaTokenizerFast.from_pretrained(spm, from_slow=True)`, `save_pretrained`);
- ggml-vocab-llama-spm.gguf.inp / .out: copied verbatim;
- decoded.json: per test string, the decode of its `.out` ids by the slow tokenizer (what
  the spm directory must give) and by the fast one (the hf directory), special tokens skipped;
- special.json: texts with special tokens (RAG-Driver's `</s>USER:` turns) and their ids
  (BOS included) from the slow tokenizer in legacy mode (what both directories give) and
  with legacy=False (which differs after a special token).

Before writing, it checks that sentencepiece itself, the slow `LlamaTokenizer` (legacy and
not) and the converted fast tokenizer all give the `.out` ids for every string, and fails
otherwise."""

import json
import os
import shutil
import sys
import tempfile

import sentencepiece as spm
import tokenizers
import transformers
from sentencepiece import sentencepiece_model_pb2 as pb
from transformers import LlamaTokenizer, LlamaTokenizerFast

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "fixtures", "tokenizer", "llama-real")
VOCAB = "models/ggml-vocab-llama-spm.gguf"
SEPARATOR = "\n__ggml_vocab_test__\n"
SPECIAL_PROBES = ["ASSISTANT: The car slows down.</s>USER: Why does the ego car doing this? ASSISTANT:",
                  "<s>Hello", "a </s> b", "</s></s>x", "x<unk>y"]


def read_gguf_vocab(llama_cpp: str):
    sys.path.insert(0, os.path.join(llama_cpp, "gguf-py"))
    from gguf import GGUFReader

    reader = GGUFReader(os.path.join(llama_cpp, VOCAB))
    fields = reader.fields
    assert fields["tokenizer.ggml.model"].contents() == "llama", "not a SentencePiece (llama) vocabulary"
    tokens = fields["tokenizer.ggml.tokens"].contents()
    scores = fields["tokenizer.ggml.scores"].contents()
    types = fields["tokenizer.ggml.token_type"].contents()
    ids = {k: fields[f"tokenizer.ggml.{k}_token_id"].contents() for k in ("unknown", "bos", "eos")}
    assert ids == {"unknown": 0, "bos": 1, "eos": 2}, ids
    assert len(tokens) == len(scores) == len(types) == 32000
    return tokens, scores, types


def model_proto(tokens, scores, types) -> bytes:
    """LLaMA's `tokenizer.model`: the GGUF pieces (llama.cpp's token types are
    SentencePiece's, NORMAL=1 .. BYTE=6) with the trainer and normalizer settings LLaMA's
    file carries."""
    m = pb.ModelProto()
    for token, score, kind in zip(tokens, scores, types):
        p = m.pieces.add()
        p.piece, p.score, p.type = token, score, kind
    t = m.trainer_spec
    t.model_type = pb.TrainerSpec.BPE
    t.vocab_size = len(tokens)
    t.byte_fallback = True
    t.split_digits = True
    t.allow_whitespace_only_pieces = True
    t.split_by_unicode_script = t.split_by_whitespace = t.split_by_number = True
    t.treat_whitespace_as_suffix = False
    t.max_sentencepiece_length = 16
    t.unk_id, t.bos_id, t.eos_id, t.pad_id = 0, 1, 2, -1
    t.unk_piece, t.bos_piece, t.eos_piece, t.pad_piece = "<unk>", "<s>", "</s>", "<pad>"
    t.unk_surface = " \u2047 "
    n = m.normalizer_spec
    n.name = "identity"
    n.precompiled_charsmap = b""
    n.add_dummy_prefix = True
    n.remove_extra_whitespaces = False
    n.escape_whitespaces = True
    return m.SerializeToString()


def read_tests(llama_cpp: str):
    with open(os.path.join(llama_cpp, VOCAB + ".inp"), encoding="utf-8", newline="") as f:
        raw = f.read()
    # As llama.cpp's tests/test-tokenizer-0.cpp reads it: every string ends with the separator.
    assert raw.endswith(SEPARATOR)
    texts = raw[: -len(SEPARATOR)].split(SEPARATOR)
    with open(os.path.join(llama_cpp, VOCAB + ".out"), encoding="utf-8") as f:
        ids = [[int(x) for x in line.split()] for line in f.read().split("\n")[: len(texts)]]
    assert len(ids) == len(texts)
    return texts, ids


def main() -> None:
    llama_cpp = sys.argv[1]
    tokens, scores, types = read_gguf_vocab(llama_cpp)
    texts, want = read_tests(llama_cpp)

    # The generated files only: README.md stays.
    spm_dir, hf_dir = os.path.join(ROOT, "spm"), os.path.join(ROOT, "hf")
    for d in (spm_dir, hf_dir):
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)
    model_path = os.path.join(spm_dir, "tokenizer.model")
    with open(model_path, "wb") as f:
        f.write(model_proto(tokens, scores, types))

    sp = spm.SentencePieceProcessor(model_file=model_path)
    slow = LlamaTokenizer(vocab_file=model_path, legacy=True)
    slow_new = LlamaTokenizer(vocab_file=model_path, legacy=False)
    with tempfile.TemporaryDirectory() as tmp:
        slow.save_pretrained(tmp)
        shutil.copy(os.path.join(tmp, "tokenizer_config.json"), spm_dir)
        fast = LlamaTokenizerFast.from_pretrained(tmp, from_slow=True, legacy=True)
    with tempfile.TemporaryDirectory() as tmp:
        fast.save_pretrained(tmp)
        config = json.load(open(os.path.join(tmp, "tokenizer_config.json"), encoding="utf-8"))
    # Kept, `add_prefix_space` makes LlamaTokenizerFast convert from the slow tokenizer again
    # on every load (the hub's LLaMA configs have none); the tokenizer.json has the prefix.
    del config["add_prefix_space"]
    with open(os.path.join(hf_dir, "tokenizer_config.json"), "w", encoding="utf-8") as f:
        json.dump(config, f, indent=2)
        f.write("\n")
    # Compact: 1.8 MB instead of 3.6 MB pretty-printed.
    fast.backend_tokenizer.save(os.path.join(hf_dir, "tokenizer.json"), pretty=False)
    fast = LlamaTokenizerFast.from_pretrained(hf_dir)

    wrong = []
    for text, ids in zip(texts, want):
        got = {
            "sentencepiece": sp.encode(text),
            "slow legacy": slow.encode(text, add_special_tokens=False),
            "slow non-legacy": slow_new.encode(text, add_special_tokens=False),
            "fast": fast.encode(text, add_special_tokens=False),
        }
        wrong += [f"{who} on {text!r}: {g} != {ids}" for who, g in got.items() if g != ids]
    if wrong:
        sys.exit("\n".join(wrong))

    for name in (".inp", ".out"):
        shutil.copy(os.path.join(llama_cpp, VOCAB + name), ROOT)
    decoded = [{"slow": slow.decode(ids, skip_special_tokens=True), "fast": fast.decode(ids, skip_special_tokens=True)}
               for ids in want]
    with open(os.path.join(ROOT, "decoded.json"), "w", encoding="utf-8") as f:
        json.dump({"versions": {"sentencepiece": spm.__version__, "transformers": transformers.__version__,
                                "tokenizers": tokenizers.__version__},
                   "decoded": decoded}, f, ensure_ascii=False, indent=1)
        f.write("\n")
    special = [{"text": t, "legacy": slow.encode(t), "non_legacy": slow_new.encode(t)} for t in SPECIAL_PROBES]
    assert all(fast.encode(c["text"]) == c["legacy"] for c in special)
    with open(os.path.join(ROOT, "special.json"), "w", encoding="utf-8") as f:
        json.dump(special, f, ensure_ascii=False)
        f.write("\n")
    print(f"{len(texts)} strings: sentencepiece, slow (legacy and not) and fast give the .out ids; "
          f"{sum(d['slow'] == t for d, t in zip(decoded, texts))} slow and "
          f"{sum(d['fast'] == t for d, t in zip(decoded, texts))} fast decodes give the text back")


if __name__ == "__main__":
    main()
