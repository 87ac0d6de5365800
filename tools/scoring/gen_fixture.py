#!/usr/bin/env python3
"""Builds the caption-scoring parity fixture for crates/ragdrive-metrics.

Makes >= 300 driving-style caption pairs deterministically (fixed seed),
scores them with pycocoevalcap (PTBTokenizer, Bleu(4), Meteor, Rouge, Cider
exactly as COCOEvalCap calls them) and writes
  fixtures/scoring/pred.json     predictions, [{"image_id", "caption"}]
  fixtures/scoring/ref.json      references (some ids have several)
  fixtures/scoring/toolkit.json  the toolkit's corpus scores, per-segment
                                 ROUGE_L/CIDEr, and its PTB tokens per caption
Run with the reference venv:  /opt/refenv/bin/python tools/scoring/gen_fixture.py
"""
import json
import os
import random

from pycocoevalcap.bleu.bleu import Bleu
from pycocoevalcap.cider.cider import Cider
from pycocoevalcap.meteor.meteor import Meteor
from pycocoevalcap.rouge.rouge import Rouge
from pycocoevalcap.tokenizer.ptbtokenizer import PTBTokenizer

SEED = 20240611
N_PAIRS = 320
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "fixtures", "scoring")

SUBJECTS = ["The car", "the car", "The ego car", "THE CAR", "The vehicle", "It", "The truck ahead", "The driver"]
ACTIONS = ["slows down", "accelerates", "stops", "turns left", "turns right", "merges into the left lane",
           "is stopped", "drives forward", "makes a U-turn", "changes lanes", "pulls over", "keeps a steady speed",
           "slows to a stop", "veers right", "backs up", "speeds up slowly", "re-enters the road", "yields"]
REASONS = ["because the light is red", "since the traffic light turned green", "because there's a car in front",
           "as the car's lane is blocked", "because it's a four-way stop", "because pedestrians don't cross",
           "since the road is clear", "to avoid the double-parked van", "because the car can't pass",
           "because the bus won't move", "as the light's turning yellow", "for a stop-sign",
           "because traffic is moving at 25 mph", "to keep a 2.5 m gap", "because of the 10,000-lb truck",
           "since it is 3:30 p.m. and busy", "because the left-turn lane ends", "because the road isn't wide",
           "as there are 2 cars ahead", "because the U.S. 101 ramp merges", "to let the cyclist's bike pass",
           "because they're crossing", "since we've reached the intersection", "because the driver's signal is on",
           "because of road work etc.", "because the speed limit is 35mph", "as it approaches a T-junction"]
EXTRAS = ["", "", "", ", then it stops", " and then turns", " -- carefully", " (slowly)", " ; it waits",
          "!", "?", " ...", " at 5-10 km/h", " near the 1st St. exit", " on Main St.", " e.g. at the light",
          " i.e. it yields", " with 1/2 lane left", ", doesn't it", " 'quickly'", ' "fast"']
TRICKY = ["", " ", ".", "The car.", "It's", "car's", "Don't stop.", "U.S.", "etc.", "10,000", "3.5", "-5",
          "well-known", "I'm here.", "The car's brakes aren't on, it won't go.", "Stop. Then go.",
          "A car; a bus: a van!", "(left) [right] {up}", "Mr. Smith's car", "it's 5 o'clock",
          "They'll go at 5 p.m. The light is red.", "rock'n'roll", "cannot", "gonna", "2:30 -- late",
          "$5 & 10%", "x-ray", "1/2 mile", "The car, which is red, stops.", "NO ENTRY"]


def sentence(rng):
    s = "%s %s %s%s" % (rng.choice(SUBJECTS), rng.choice(ACTIONS), rng.choice(REASONS), rng.choice(EXTRAS))
    if rng.random() < 0.7:
        s += "."
    if rng.random() < 0.1:
        s = s.capitalize()
    if rng.random() < 0.1:
        s = "  " + s + "  "
    return s


def mutate(rng, s):
    """A hypothesis: the reference with words dropped, swapped or replaced."""
    words = s.split()
    out = []
    for w in words:
        r = rng.random()
        if r < 0.1:
            continue
        if r < 0.2:
            out.append(rng.choice(["car", "the", "light", "slows", "red", "lane", "stops", "it's", "don't", "5"]))
        else:
            out.append(w)
    if rng.random() < 0.2:
        out.reverse()
    return " ".join(out)


def build(rng):
    preds, refs = [], []
    for i in range(N_PAIRS):
        image_id = i if i % 3 == 0 else "clip_%04d" % i
        n_refs = 1 if rng.random() < 0.8 else rng.randint(2, 3)
        ref_caps = [sentence(rng) for _ in range(n_refs)]
        roll = rng.random()
        if i % 40 == 7:
            hyp = ""  # empty hypotheses
        elif roll < 0.1:
            hyp = rng.choice(TRICKY)
        elif roll < 0.2:
            hyp = ref_caps[0]
        elif roll < 0.3:
            hyp = sentence(rng)
        else:
            hyp = mutate(rng, ref_caps[0])
        if i % 50 == 11:
            ref_caps[0] = rng.choice(TRICKY[3:])
        preds.append({"image_id": image_id, "caption": hyp})
        refs.extend({"image_id": image_id, "caption": c} for c in ref_caps)
    return preds, refs


def main():
    rng = random.Random(SEED)
    preds, refs = build(rng)
    gts, res = {}, {}
    for r in refs:
        gts.setdefault(r["image_id"], []).append({"caption": r["caption"]})
    for p in preds:
        res[p["image_id"]] = [{"caption": p["caption"]}]
    res = {k: res[k] for k in gts}  # same id order on both sides

    tokenizer = PTBTokenizer()
    gts_tok = tokenizer.tokenize(gts)
    res_tok = tokenizer.tokenize(res)
    assert list(gts_tok) == list(gts) and list(res_tok) == list(res), "toolkit dropped captions"

    scores = {}
    bleu, _ = Bleu(4).compute_score(gts_tok, res_tok, verbose=0)
    for k, b in enumerate(bleu):
        scores["Bleu_%d" % (k + 1)] = b
    scores["METEOR"], _ = Meteor().compute_score(gts_tok, res_tok)
    scores["ROUGE_L"], rouge_each = Rouge().compute_score(gts_tok, res_tok)
    scores["CIDEr"], cider_each = Cider().compute_score(gts_tok, res_tok)

    toolkit = {
        "scores": {k: float(v) for k, v in scores.items()},
        "rouge_l_per_segment": [float(x) for x in rouge_each],
        "cider_per_segment": [float(x) for x in cider_each],
        "ref_tokens": [c for k in gts for c in gts_tok[k]],
        "pred_tokens": [res_tok[k][0] for k in gts],
    }
    os.makedirs(OUT, exist_ok=True)
    for name, data in [("pred.json", preds), ("ref.json", refs), ("toolkit.json", toolkit)]:
        with open(os.path.join(OUT, name), "w") as f:
            json.dump(data, f, indent=0, ensure_ascii=False)
            f.write("\n")
    print(json.dumps(toolkit["scores"], indent=1))


if __name__ == "__main__":
    main()
