"""Generate fixtures/memory/tfidf_sklearn.json: scikit-learn TF-IDF similarities and the
mined positive/negative lists the Rust `tfidf` module must reproduce.

Run by hand (never by tests):  /opt/refenv/bin/python tools/memory/gen_tfidf_fixture.py

The similarity is RAG-Driver's (retrieval/matching.py): TfidfVectorizer() defaults on
`action + " " + justification`, cosine_similarity, diagonal zeroed. The mining follows
the crate's documented rule (crates/ragdrive-memory/src/tfidf/mining.rs): positives are
ranks 1..4 of the other samples by descending similarity, negatives ranks
[min(200, m//4), min(3000, start+1000, m//2)) by ascending similarity, ties broken by
ascending index (numpy's stable argsort), the anchor never a candidate.
"""

import json
import random
from pathlib import Path

import numpy as np
import sklearn
from sklearn.feature_extraction.text import TfidfVectorizer
from sklearn.metrics.pairwise import cosine_similarity

OUT = Path(__file__).resolve().parents[2] / "fixtures" / "memory" / "tfidf_sklearn.json"

ACTIONS = [
    "The car slows down", "The car is stopped", "The car accelerates",
    "The car turns left", "The car turns right", "The car merges into the left lane",
    "The car drives forward", "The car slows to a stop", "The car backs up",
    "The car is driving slowly", "The car stays stopped", "The car speeds up",
    "THE CAR Slows Down!", "The car drives down the road",
]
JUSTIFICATIONS = [
    "because the light is red", "because the light turned green",
    "since traffic is moving", "because there is a pedestrian crossing the street",
    "as the lane is clear", "because the car in front stopped",
    "to turn at the intersection", "because of a stop sign", "to park in the car_park",
    "because traffic is stopped", "since the road is clear", "to avoid a cyclist",
    "because it's a 4-way stop", "near the café on 2nd street",
]
EXTRAS = ["", "", "", " at the intersection", " on I-95", " in heavy traffic", " slowly", " again"]


def make_docs(n, seed):
    rng = random.Random(seed)
    docs = []
    for _ in range(n):
        action = rng.choice(ACTIONS) + rng.choice(EXTRAS)
        docs.append(action + " " + rng.choice(JUSTIFICATIONS))
    # Edge cases: a document without any token, and an exact duplicate.
    docs[3] = "A . ? !"
    docs[5] = docs[4]
    return docs


def bands(n, pos=(1, 4), neg=(200, 3000), max_neg=1000):
    m = n - 1
    pos_end = min(pos[1], m)
    pos_start = min(pos[0], pos_end)
    neg_start = min(neg[0], m // 4)
    neg_end = max(min(neg[1], neg_start + max_neg, m // 2), neg_start)
    return (pos_start, pos_end), (neg_start, neg_end)


def mine(sim):
    n = sim.shape[0]
    (ps, pe), (ns, ne) = bands(n)
    sim = sim.copy()
    np.fill_diagonal(sim, 0)
    positives, negatives = [], []
    for i in range(n):
        desc = [int(j) for j in np.argsort(-sim[i], kind="stable") if j != i]
        asc = [int(j) for j in np.argsort(sim[i], kind="stable") if j != i]
        p = desc[ps:pe]
        positives.append(p)
        negatives.append([j for j in asc[ns:ne] if j not in p])
    return positives, negatives


def case(n, seed):
    docs = make_docs(n, seed)
    vec = TfidfVectorizer()
    x = vec.fit_transform(docs)
    sim = cosine_similarity(x)
    positives, negatives = mine(sim)
    return docs, vec, sim, positives, negatives


def main():
    small_docs, vec, sim, pos, neg = case(90, 1)
    small = {
        "docs": small_docs,
        "vocabulary": [str(t) for t in vec.get_feature_names_out()],
        "idf": [float(v) for v in vec.idf_],
        "similarity": [[float(v) for v in row] for row in sim],
        "positives": pos,
        "negatives": neg,
    }
    large_docs, _, sim, pos, neg = case(2500, 2)
    sim_rows = [0, 777, 1500, 2499]
    neg_rows = list(range(0, 2500, 250))
    large = {
        "docs": large_docs,
        "similarity_rows": {str(i): [float(v) for v in sim[i]] for i in sim_rows},
        "positives": pos,
        "negatives": {str(i): neg[i] for i in neg_rows},
        # sum over ranks r of (r + 1) * index, for every anchor's negatives
        "negative_digests": [sum((r + 1) * j for r, j in enumerate(ns)) for ns in neg],
        "negative_counts": [len(ns) for ns in neg],
    }
    fixture = {
        "generator": "tools/memory/gen_tfidf_fixture.py",
        "sklearn_version": sklearn.__version__,
        "small": small,
        "large": large,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(fixture, separators=(",", ":"), ensure_ascii=False))
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
