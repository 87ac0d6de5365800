"""Train the tiny RAG-Driver that `ragdrive demo` bundles (CPU, PyTorch) and export it.

    nice -n 10 /opt/lbenv/bin/python tools/demo_model/train.py --train /tmp/demo-build/train/manifest.jsonl \
        --out assets/model --work /tmp/demo-build

Steps: prompt.py self-test (prompt.rs's expected strings), TF-IDF neighbours, BPE
tokenizer, instruction tuning on RA-ICL conversations (2 retrieved examples, 20% without
retrieval), export in the original Video-LLaVA layout (f16). See README.md.
"""

import argparse
import json
import math
import random
import time
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

import common
import prompt

SEED = 20261212
VOCAB_SIZE = 1024  # requested; the trainer stops when the corpus has no more pairs
TOP_K = 5  # examples are sampled among the 5 most TF-IDF-similar other clips
NO_RETRIEVAL_P = 0.2


def build_corpus(rows, top):
    """Every text piece the layout encodes: turn-0 prefixes split at <video> (k=2 with
    each clip's two nearest neighbours, and k=0), the turn texts, the answers."""
    corpus = []
    for i, r in enumerate(rows):
        for examples in ([rows[j] for j in top[i][:2]], []):
            corpus.extend(common.conversation(r, examples).turn_prefix(0).split(prompt.VIDEO_MARKER))
        corpus.extend(" " + a for a in common.answers_of(r))
    corpus.extend(common.turn_text(t) for t in (1, 2))
    return corpus


def epoch_samples(n, top, rng):
    """[(query, [example indices])], 20% with no retrieval, else 2 of the top 5 (order as drawn)."""
    out = []
    for i in range(n):
        if rng.random() < NO_RETRIEVAL_P:
            out.append((i, []))
        else:
            out.append((i, rng.sample(top[i], 2)))
    return out


def make_batches(samples, batch, rng):
    """Batches of equal k (k=0 prompts are a third as long), shuffled."""
    batches = []
    for k in (0, 2):
        group = [s for s in samples if len(s[1]) == k]
        rng.shuffle(group)
        batches += [group[i : i + batch] for i in range(0, len(group), batch)]
    rng.shuffle(batches)
    return batches


def collate(batch, encoded, n_rows):
    """-> ids, video_index, labels, attention_mask, clip list (videos to encode)."""
    clips, clip_pos = [], {}
    seqs = []
    for q, ex in batch:
        ids, slot, labels = encoded[(q, tuple(ex))]
        vids = list(ex) + [q]
        local = []
        for c in vids:
            if c not in clip_pos:
                clip_pos[c] = len(clips)
                clips.append(c)
            local.append(clip_pos[c])
        vindex = [-1 if s < 0 else local[s // n_rows] * n_rows + s % n_rows for s in slot]
        seqs.append((ids, vindex, labels))
    n = max(len(s[0]) for s in seqs)
    B = len(seqs)
    ids_t = torch.zeros((B, n), dtype=torch.long)
    vid_t = torch.full((B, n), -1, dtype=torch.long)
    lab_t = torch.full((B, n), -100, dtype=torch.long)
    mask_t = torch.zeros((B, n), dtype=torch.long)
    for b, (ids, vindex, labels) in enumerate(seqs):
        L = len(ids)
        ids_t[b, :L] = torch.tensor(ids)
        vid_t[b, :L] = torch.tensor(vindex)
        lab_t[b, :L] = torch.tensor(labels)
        mask_t[b, :L] = 1
    return ids_t, vid_t, lab_t, mask_t, clips


def forward_loss(model, pixels, batch, encoded):
    ids, vid, labels, mask, clips = collate(batch, encoded, common.ROWS_PER_VIDEO)
    rows = model.video_rows(pixels[clips])
    emb = model.embed(ids, vid, rows)
    out = model.llm(inputs_embeds=emb, attention_mask=mask, labels=labels, use_cache=False)
    return out.loss, int((labels[:, 1:] != -100).sum())


def export(model, tok, out_dir, vocab_size):
    """Original Video-LLaVA layout, f16: config.json, model.safetensors (LLM + projector),
    tokenizer, generation_config.json, video_tower/ (LanguageBind config + vision_model.*)."""
    out = Path(out_dir)
    (out / "video_tower").mkdir(parents=True, exist_ok=True)
    half = lambda t: t.detach().to(torch.float16).contiguous()
    llm = {k: half(v) for k, v in model.llm.state_dict().items() if "rotary_emb" not in k}
    for i in (0, 2):
        llm[f"model.mm_projector.{i}.weight"] = half(model.mm_projector[i].weight)
        llm[f"model.mm_projector.{i}.bias"] = half(model.mm_projector[i].bias)
    save_file(dict(sorted(llm.items())), str(out / "model.safetensors"), metadata={"format": "pt"})
    cfg = dict(common.LLM_CONFIG)
    cfg.update(
        {
            "architectures": ["LlavaLlamaForCausalLM"],
            "model_type": "llava",
            "vocab_size": vocab_size,
            "initializer_range": 0.02,
            "rope_scaling": None,
            "attention_bias": False,
            "mlp_bias": False,
            "use_cache": True,
            "torch_dtype": "float16",
            "mm_video_tower": "video_tower",
            "mm_image_tower": None,
            "mm_projector_type": "mlp2x_gelu",
            "mm_hidden_size": common.VISION_CONFIG["hidden_size"],
            "mm_vision_select_layer": common.FEATURE_LAYER,
            "mm_vision_select_feature": "patch",
            "mm_use_im_start_end": False,
            "mm_use_im_patch_token": False,
            "image_aspect_ratio": "pad",
            "freeze_mm_mlp_adapter": False,
            "tune_mm_mlp_adapter": False,
            "use_mm_proj": True,
        }
    )
    (out / "config.json").write_text(json.dumps(dict(sorted(cfg.items())), indent=2) + "\n")
    (out / "generation_config.json").write_text(
        json.dumps({"bos_token_id": 1, "eos_token_id": 2, "pad_token_id": 0, "do_sample": False}, indent=2) + "\n"
    )
    tok.save(str(out / "tokenizer.json"))
    (out / "tokenizer_config.json").write_text(
        json.dumps(
            {
                "tokenizer_class": "PreTrainedTokenizerFast",
                "bos_token": "<s>",
                "eos_token": "</s>",
                "unk_token": "<unk>",
                "pad_token": "<unk>",
                "add_bos_token": True,
                "model_max_length": common.LLM_CONFIG["max_position_embeddings"],
                "clean_up_tokenization_spaces": False,
            },
            indent=2,
        )
        + "\n"
    )
    _, LanguageBindVideoConfig, _ = common.import_languagebind()
    lb_cfg = LanguageBindVideoConfig(
        text_config=common.TEXT_CONFIG,
        vision_config=common.VISION_CONFIG,
        projection_dim=common.VISION_CONFIG["projection_dim"],
    )
    lb_cfg.save_pretrained(str(out / "video_tower"))
    tower = {
        k: half(v) for k, v in model.tower.state_dict().items() if k.startswith("vision_model.") and not k.endswith("position_ids")
    }
    save_file(dict(sorted(tower.items())), str(out / "video_tower" / "model.safetensors"), metadata={"format": "pt"})


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", required=True, type=Path, help="synth manifest.jsonl of the training clips")
    ap.add_argument("--out", required=True, type=Path, help="model directory to write (assets/model)")
    ap.add_argument("--work", required=True, type=Path, help="scratch dir: checkpoint, log")
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--time-steps", type=int, default=0, help="only time this many steps and exit")
    ap.add_argument("--max-minutes", type=float, default=33.0, help="training time budget (see the loop)")
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    prompt.self_test()
    print("prompt.py reproduces prompt.rs's expected strings")
    random.seed(SEED)
    np.random.seed(SEED)
    torch.manual_seed(SEED)

    rows = common.read_manifest(args.train)
    n = len(rows)
    top = common.tfidf_top(rows, TOP_K)
    print(f"{n} training clips, kinds {dict(Counter(r['kind'] for r in rows))}")
    same_kind = np.mean([rows[j]["kind"] == rows[i]["kind"] for i in range(n) for j in top[i]])
    print(f"TF-IDF top-{TOP_K}: {same_kind:.3f} of the neighbours share the query's kind")

    tok = common.build_tokenizer(build_corpus(rows, top), VOCAB_SIZE)
    vocab = tok.get_vocab_size()
    print(f"tokenizer: {vocab} tokens")

    t0 = time.time()
    pixels = torch.stack([common.load_pixels(r["frame_paths"]) for r in rows])
    print(f"pixels {tuple(pixels.shape)} loaded in {time.time() - t0:.1f}s")

    model = common.DemoModel(vocab)
    model.train()
    n_params = sum(p.numel() for p in model.parameters())
    print(f"parameters: {n_params / 1e6:.2f} M")

    # Pre-tokenise every (query, examples) combination the epochs will use.
    rng = random.Random(SEED)
    plan = [epoch_samples(n, top, rng) for _ in range(args.epochs)]
    encoded = {}
    for samples in plan:
        for q, ex in samples:
            key = (q, tuple(ex))
            if key not in encoded:
                ids, slot, labels, _ = common.layout(tok, rows[q], [rows[j] for j in ex], common.answers_of(rows[q]))
                assert len(ids) <= common.LLM_CONFIG["max_position_embeddings"], len(ids)
                encoded[key] = (ids, slot, labels)
    lens = [len(v[0]) for v in encoded.values()]
    print(f"sequence lengths: min {min(lens)} max {max(lens)} mean {np.mean(lens):.0f}")
    batches = [make_batches(s, args.batch, rng) for s in plan]
    total_steps = sum(len(b) for b in batches)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, betas=(0.9, 0.98), weight_decay=0.01)
    budget_s = args.max_minutes * 60

    def lr_at(p):
        """Linear warm-up over the first 3% of training, then cosine decay to 10%."""
        w = 0.03
        return args.lr * (p / w if p < w else 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * (p - w) / (1 - w))))

    print(f"{args.epochs} epochs, {total_steps} steps of batch {args.batch}, lr {args.lr}, "
          f"time budget {args.max_minutes} min")
    # Progress p = max(steps done / planned steps, elapsed / budget): on a machine as fast as
    # the run was sized for, p is step-bound and the run is deterministic; if the shared
    # machine is slower, the time budget takes over (the log and summary say so) and the
    # learning-rate schedule still ends at its final value.
    start = time.time()
    step = 0
    log = []
    time_bound = False
    done = False
    for epoch, epoch_batches in enumerate(batches):
        run_loss, run_tok = 0.0, 0
        for batch in epoch_batches:
            elapsed = time.time() - start
            p = max(step / total_steps, elapsed / budget_s)
            if p >= 1.0:
                time_bound = step < total_steps
                done = True
                break
            for g in opt.param_groups:
                g["lr"] = lr_at(p)
            loss, ntok = forward_loss(model, pixels, batch, encoded)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            step += 1
            run_loss += loss.item() * ntok
            run_tok += ntok
            if args.time_steps and step == args.time_steps:
                el = time.time() - start
                print(f"timing: {step} steps in {el:.1f}s = {el / step:.2f} s/step; "
                      f"{total_steps} steps would take {el / step * total_steps / 60:.1f} min")
                return
            if step % 20 == 0 or step == total_steps:
                el = time.time() - start
                print(f"epoch {epoch} step {step}/{total_steps} loss {run_loss / run_tok:.4f} "
                      f"lr {opt.param_groups[0]['lr']:.2e} progress {p:.3f} {el / 60:.1f} min", flush=True)
                log.append({"epoch": epoch, "step": step, "loss": run_loss / run_tok, "minutes": el / 60})
                run_loss, run_tok = 0.0, 0
        if done:
            break
    if time_bound:
        print(f"time budget reached at step {step} of {total_steps}: the schedule was time-bound")
    train_minutes = (time.time() - start) / 60
    print(f"training: {train_minutes:.1f} min, {step} steps")

    model.eval()
    args.work.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), args.work / "demo_model_f32.pt")
    export(model, tok, args.out, vocab)
    summary = {
        "seed": SEED,
        "clips": n,
        "vocab": vocab,
        "parameters": n_params,
        "epochs": args.epochs,
        "steps": step,
        "batch": args.batch,
        "lr": args.lr,
        "train_minutes": train_minutes,
        "final_loss": log[-1]["loss"] if log else None,
        "time_bound": time_bound,
        "log": log,
    }
    (args.work / "train_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"exported to {args.out}")


if __name__ == "__main__":
    main()
