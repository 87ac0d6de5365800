"""Checks the exported demo model against the engine binary, and previews its answers.

    /opt/lbenv/bin/python tools/demo_model/verify.py --model assets/model --ragdrive /tmp/ragdrive-snapshot \
        --work /tmp/demo-build --train /tmp/demo-build/train/manifest.jsonl \
        --memory /tmp/demo-build/train/memory-train.jsonl \
        --clips assets/clips/suburb/manifest.jsonl assets/clips/city-night/manifest.jsonl

1. The exported files reload into the reference classes (f16 -> f32); the truncated tower
   forward train.py uses equals LanguageBind's full forward `hidden_states[-2]`.
2. `ragdrive probe vision --frames ...` on a held-out clip of each domain: `pixel_values`,
   `hidden`, `projected` against PyTorch on the exported weights.
3. `ragdrive probe lm` on a text-only prompt (f32 and f16 weight storage): logits.
4. Tokenization: the Rust `tokenizers` crate (through --tokprobe, a tiny binary built
   against the engine's tokenizers build, see README.md) on every piece of the layout,
   and `ragdrive generate --prompt` (prompt token count and greedy ids).
5. Greedy 3-turn answers from PyTorch on the held-out clips, with two examples from the
   memory clips (picked by TF-IDF on the query's ground truth: the oracle the retriever is
   trained to approximate) and without retrieval; teacher-forced answer loss per domain.
Writes $WORK/verify.json.
"""

import argparse
import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from tokenizers import Tokenizer
from transformers import DynamicCache

import common
import prompt


def load_exported(model_dir):
    model_dir = Path(model_dir)
    tok = Tokenizer.from_file(str(model_dir / "tokenizer.json"))
    cfg = json.loads((model_dir / "config.json").read_text())
    model = common.DemoModel(cfg["vocab_size"])
    sd = {k: v.float() for k, v in load_file(str(model_dir / "model.safetensors")).items()}
    proj = {k[len("model.mm_projector.") :]: sd.pop(k) for k in list(sd) if k.startswith("model.mm_projector.")}
    model.mm_projector.load_state_dict(proj)
    missing, unexpected = model.llm.load_state_dict(sd, strict=False)
    assert not unexpected and all("rotary" in m for m in missing), (missing, unexpected)
    tower = {k: v.float() for k, v in load_file(str(model_dir / "video_tower" / "model.safetensors")).items()}
    missing, unexpected = model.tower.load_state_dict(tower, strict=False)
    assert not unexpected and all(m.endswith("position_ids") for m in missing), (missing, unexpected)
    _, LanguageBindVideoConfig, _ = common.import_languagebind()
    lb = LanguageBindVideoConfig.from_pretrained(str(model_dir / "video_tower"))
    for k, v in common.VISION_CONFIG.items():
        assert getattr(lb.vision_config, k) == v, (k, getattr(lb.vision_config, k), v)
    model.eval()
    return model, tok, cfg


def rel(a, b):
    """max |a - b| / max |b|, and max |a - b|."""
    a, b = torch.as_tensor(a).double(), torch.as_tensor(b).double()
    d = float((a - b).abs().max())
    return d / float(b.abs().max()), d


def run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{r.stderr}")
    return r


class Greedy:
    """3-turn greedy decoding with the KV cache, in the scheduler's token layout."""

    def __init__(self, model, tok):
        self.model, self.tok = model, tok

    @torch.no_grad()
    def conversation(self, query, query_px, examples, example_px, max_new=40):
        ids, slot, _, _ = common.layout(self.tok, query, examples, None)
        px = torch.stack(list(example_px) + [query_px])
        rows = self.model.video_rows(px)
        emb = self.model.embed(torch.tensor([ids]), torch.tensor([slot]), rows)
        out = self.model.llm(inputs_embeds=emb, past_key_values=DynamicCache(), use_cache=True)
        past, logits = out.past_key_values, out.logits[0, -1]
        answers, raw, n_prompt = [], [], len(ids)
        for turn in range(3):
            if turn > 0:
                feed = [common.EOS] + common.enc(self.tok, common.turn_text(turn))
                out = self.model.llm(input_ids=torch.tensor([feed]), past_key_values=past, use_cache=True)
                past, logits = out.past_key_values, out.logits[0, -1]
            gen = []
            for _ in range(max_new):
                t = int(logits.argmax())
                if t == common.EOS:
                    break
                gen.append(t)
                out = self.model.llm(input_ids=torch.tensor([[t]]), past_key_values=past, use_cache=True)
                past, logits = out.past_key_values, out.logits[0, -1]
            raw.append(self.tok.decode(gen))
            answers.append(raw[-1].strip())
        return answers, raw, n_prompt


@torch.no_grad()
def answer_loss(model, tok, query, query_px, examples, example_px):
    ids, slot, labels, _ = common.layout(tok, query, examples, common.answers_of(query))
    rows = model.video_rows(torch.stack(list(example_px) + [query_px]))
    emb = model.embed(torch.tensor([ids]), torch.tensor([slot]), rows)
    return float(model.llm(inputs_embeds=emb, labels=torch.tensor([labels])).loss)


SIGNAL_RE = re.compile(r"^Speed: (-?\d+(?:\.\d+)?) Course: (-?\d+(?:\.\d+)?)$")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, type=Path)
    ap.add_argument("--ragdrive", required=True)
    ap.add_argument("--work", required=True, type=Path)
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--memory", required=True, type=Path)
    ap.add_argument("--clips", required=True, nargs="+", type=Path)
    ap.add_argument("--tokprobe", default="/tmp/tokprobe/tokprobe", help="Rust tokenizers probe binary (optional)")
    args = ap.parse_args()
    torch.set_num_threads(2)
    torch.manual_seed(0)
    prompt.self_test()
    work = args.work / "verify"
    work.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"))
    report = {}

    model, tok, cfg = load_exported(args.model)
    train_rows = common.read_manifest(args.train)
    action_kind = {r["action"]: r["kind"] for r in train_rows}
    memory = common.read_manifest(args.memory)
    mem_px = [common.load_pixels(r["frame_paths"]) for r in memory]
    domains = {p.parent.name: common.read_manifest(p) for p in args.clips}

    # 1. truncated tower forward == LanguageBind's full forward hidden_states[-2]
    q0 = domains[next(iter(domains))][0]
    px0 = common.load_pixels(q0["frame_paths"])
    with torch.no_grad():
        full = model.tower(pixel_values=px0.unsqueeze(0).permute(0, 2, 1, 3, 4), output_hidden_states=True)
        trunc = model.tower_features(px0.unsqueeze(0))
    report["tower_truncated_vs_full_max_abs"] = float((full.hidden_states[-2] - trunc).abs().max())
    assert report["tower_truncated_vs_full_max_abs"] == 0.0, report
    print(f"tower: truncated forward == full forward hidden_states[-2] (max |diff| 0)")

    # 2. probe vision
    report["probe_vision"] = {}
    for name, rows in domains.items():
        clip = rows[0]
        out = work / f"vision-{name}.safetensors"
        run([args.ragdrive, "probe", "vision", "--model", str(args.model), "--frames", *clip["frame_paths"], "--out", str(out)], env=env)
        rust = load_file(str(out))
        px = common.load_pixels(clip["frame_paths"])
        with torch.no_grad():
            hidden = model.tower_features(px.unsqueeze(0))
            projected = model.video_rows(px.unsqueeze(0))[0]
        r = {
            "clip": clip["id"],
            "pixel_values_max_abs": rel(rust["pixel_values"], px)[1],
            "hidden_rel": rel(rust["hidden"], hidden)[0],
            "projected_shape": list(rust["projected"].shape),
            "projected_max_abs": rel(rust["projected"], projected)[1],
            "projected_max_value": float(projected.abs().max()),
            "projected_rel": rel(rust["projected"], projected)[0],
        }
        report["probe_vision"][name] = r
        print(f"probe vision {name} {clip['id']}: {r}")
        assert r["projected_rel"] <= 1e-2, r

    # 3. probe lm on a text-only prompt (the k=0 conversation text, <video> removed)
    q = domains[next(iter(domains))][1]
    text = common.conversation(q, []).full_text(common.answers_of(q)).replace(prompt.VIDEO_MARKER, "")
    ids = common.enc(tok, text, True)
    with torch.no_grad():
        ref = model.llm(input_ids=torch.tensor([ids])).logits[0]
    save_file({"ids": torch.tensor(ids, dtype=torch.int64)}, str(work / "lm_ids.safetensors"))
    report["probe_lm"] = {"tokens": len(ids), "max_abs_logit": float(ref.abs().max())}
    for weights in ("f32", "f16"):
        out = work / f"lm-{weights}.safetensors"
        run([args.ragdrive, "probe", "lm", "--model", str(args.model), "--ids-file", str(work / "lm_ids.safetensors"),
             "--out", str(out), "--weights", weights], env=env)
        logits = load_file(str(out))["logits"]
        r_rel, r_abs = rel(logits, ref)
        agree = float((logits.argmax(-1) == ref.argmax(-1)).double().mean())
        report["probe_lm"][weights] = {"max_abs": r_abs, "rel": r_rel, "argmax_agreement": agree}
        print(f"probe lm ({weights} weights, {len(ids)} tokens): max |diff| {r_abs:.2e} "
              f"(max |logit| {report['probe_lm']['max_abs_logit']:.1f}), argmax agreement {agree:.4f}")

    # 4. tokenization: every piece of the layout, Python vs Rust
    items = []
    for name, rows in domains.items():
        for i, query in enumerate(rows[:3]):
            examples = [memory[j] for j in (i, i + 1)]
            conv = common.conversation(query, examples)
            pieces = conv.turn_prefix(0).split(prompt.VIDEO_MARKER)
            items.append((pieces[0], True))
            items += [(p, False) for p in pieces[1:]]
            items += [(" " + a, False) for a in common.answers_of(query)]
            items.append((conv.full_text(common.answers_of(query)), True))
    items += [(common.turn_text(t), False) for t in (1, 2)]
    items += [("</s>", False), ("a</s>USER: b", True), ("Speed: -0.0 Course: 12.34", False), ("  two  spaces\n\tnaïve 速度 🚗", False)]
    py = [{"ids": tok.encode(t, add_special_tokens=s).ids, "decoded": tok.decode(tok.encode(t, add_special_tokens=s).ids)} for t, s in items]
    if Path(args.tokprobe).exists():
        rust = json.loads(run([args.tokprobe, str(args.model / "tokenizer.json")], input=json.dumps(items)).stdout)
        same_ids = sum(a["ids"] == b["ids"] for a, b in zip(py, rust))
        same_dec = sum(a["decoded"] == b["decoded"] for a, b in zip(py, rust))
        report["tokenizer_rust_crate"] = {"strings": len(items), "same_ids": same_ids, "same_decode": same_dec,
                                          "tokens": sum(len(a["ids"]) for a in py)}
        print(f"tokenizer (Rust crate): {same_ids}/{len(items)} strings same ids, {same_dec}/{len(items)} same decode")
        assert same_ids == len(items)
    # generate --prompt: token count and greedy ids on the text-only prompt's turn-0 part
    gen_text = common.conversation(q, []).turn_prefix(0).replace(prompt.VIDEO_MARKER, "")
    gen_ids = common.enc(tok, gen_text, True)
    with torch.no_grad():
        cur, greedy = list(gen_ids), []
        for _ in range(12):
            t = int(model.llm(input_ids=torch.tensor([cur])).logits[0, -1].argmax())
            if t == common.EOS:
                break
            greedy.append(t)
            cur.append(t)
    r = json.loads(run([args.ragdrive, "generate", "--model", str(args.model), "--prompt", gen_text,
                        "--max-new-tokens", "12", "--json", "--weights", "f32"], env=env).stdout)
    report["generate_prompt"] = {"python_tokens": len(gen_ids), "rust_tokens": r["prompt_tokens"],
                                 "python_greedy": greedy, "rust_greedy": [i for i in r["ids"] if i != common.EOS],
                                 "rust_text": r["text"], "python_text": tok.decode(greedy)}
    print(f"generate --prompt: {report['generate_prompt']}")

    # 5. greedy answers and teacher-forced loss on held-out clips
    greedy_dec = Greedy(model, tok)
    mem_top = None
    from sklearn.feature_extraction.text import TfidfVectorizer
    from sklearn.metrics.pairwise import cosine_similarity

    vec = TfidfVectorizer().fit([m["action"] + " " + m["justification"] for m in memory])
    mem_m = vec.transform([m["action"] + " " + m["justification"] for m in memory])
    report["heldout"] = {}
    for name, rows in domains.items():
        per = {"k2": [], "k0": []}
        for query in rows:
            px = common.load_pixels(query["frame_paths"])
            sim = cosine_similarity(vec.transform([query["action"] + " " + query["justification"]]), mem_m)[0]
            ex_idx = [int(j) for j in np.argsort(-sim, kind="stable")[:2]]
            for key, ex in (("k2", ex_idx), ("k0", [])):
                answers, raw, n_prompt = greedy_dec.conversation(query, px, [memory[j] for j in ex], [mem_px[j] for j in ex])
                m = SIGNAL_RE.match(answers[2])
                speed_err = abs(float(m.group(1)) - query["signals"]["speed"][7]) if m else None
                course_err = abs(float(m.group(2)) - query["signals"]["course"][7]) if m else None
                loss = answer_loss(model, tok, query, px, [memory[j] for j in ex], [mem_px[j] for j in ex])
                per[key].append({
                    "id": query["id"], "kind": query["kind"], "examples": [memory[j]["id"] for j in ex],
                    "example_kinds": [memory[j]["kind"] for j in ex], "prompt_tokens": n_prompt,
                    "truth": common.answers_of(query), "answers": answers, "raw_decoded": raw,
                    "predicted_kind": action_kind.get(answers[0]), "speed_abs_err": speed_err,
                    "course_abs_err": course_err, "answer_loss": loss,
                })
        summary = {}
        for key, items_ in per.items():
            n = len(items_)
            parsed = [x for x in items_ if x["speed_abs_err"] is not None]
            summary[key] = {
                "clips": n,
                "action_kind_accuracy": sum(x["predicted_kind"] == x["kind"] for x in items_) / n,
                "signal_parsed": len(parsed),
                "speed_mae": float(np.mean([x["speed_abs_err"] for x in parsed])) if parsed else None,
                "course_mae": float(np.mean([x["course_abs_err"] for x in parsed])) if parsed else None,
                "mean_answer_loss": float(np.mean([x["answer_loss"] for x in items_])),
            }
        report["heldout"][name] = {"summary": summary, "clips": per}
        print(f"\n== held-out {name}: {json.dumps(summary)}")
        for x in per["k2"][:4]:
            print(f"  {x['id']} ({x['kind']}; examples {x['example_kinds']}, {x['prompt_tokens']} prompt positions)")
            for t, (a, g) in enumerate(zip(x["answers"], x["truth"])):
                print(f"    A{t + 1}: {a!r}   [truth: {g!r}]")
    (args.work / "verify.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"\nwrote {args.work / 'verify.json'}")


if __name__ == "__main__":
    main()
