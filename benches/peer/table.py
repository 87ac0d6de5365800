#!/usr/bin/env python3
"""The markdown table of benches/peer/run.sh: reads DIR/<shape>.<format>.{ragdrive,vulkan,cpu}.json
(ragdrive bench --json, llama-bench -o json) and prints one row per (shape, format, test).
Fails when llama.cpp's Vulkan run was not on ragdrive's adapter (--adapter).

Fractions: a pp row's is matmul GFLOPS over the adapter's FMA peak, a tg row's is weight
GB/s over its copy bandwidth, both as ragdrive's bench measured them in that model's run.
llama.cpp's fraction applies the same work per token (ragdrive's matmul GFLOP per prompt
token, weight bytes per generated token: the block layouts are GGUF's, so the bytes are the
same) to llama.cpp's tokens/s."""

import argparse
import json
import sys
from pathlib import Path


def llama_rates(path, adapter=None):
    """{"pp512": (t/s, stddev), "tg32": ...} of a llama-bench JSON file; checks the GPU it ran on."""
    rates = {}
    for r in json.loads(path.read_text()):
        if adapter is not None and adapter.lower() not in r.get("gpu_info", "").lower():
            sys.exit(f"{path}: llama.cpp ran on `{r.get('gpu_info')}`, not on ragdrive's adapter `{adapter}`")
        test = f"pp{r['n_prompt']}" if r["n_prompt"] > 0 else f"tg{r['n_gen']}"
        rates[test] = (r["avg_ts"], r.get("stddev_ts", 0.0))
    return rates


def ragdrive_run(path):
    """ragdrive's rates, its work per token and limits, and its memory, or None without a run."""
    if not path.exists():
        return None
    r = json.loads(path.read_text())
    pp, tg = f"pp{r['pp_tokens']}", f"tg{r['tg_tokens']}"
    limits = r["limits"]
    return {
        "reps": r["reps"],
        "rates": {pp: (r["pp_tokens_per_s"], r["pp_stddev"]), tg: (r["tg_tokens_per_s"], r["tg_stddev"])},
        # fraction of the limit per token/s, the same for any engine running this work
        "per_rate": {
            pp: r["pp_matmul_gflops"] / r["pp_tokens_per_s"] / limits["fma_gflops"],
            tg: r["tg_weight_gb_per_s"] / r["tg_tokens_per_s"] / limits["copy_gb_per_s"],
        },
        "limits": limits,
        "storage": r.get("weight_storage", "buffer"),
        "rss": (r["load_peak_rss_bytes"], r["load_rss_fraction_of_limit"], r["peak_rss_bytes"]),
    }


def rate_cell(v):
    if v is None:
        return "n/a"
    rate, sd = v[0], v[1]
    return f"{rate:.2f} ± {sd:.2f}" if sd else f"{rate:.2f}"


def frac(run, test, rate):
    if run is None or rate is None or test not in run["per_rate"]:
        return "n/a"
    return f"{rate[0] * run['per_rate'][test]:.3f}"


def gib(n):
    return f"{n / 2**30:.2f}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", type=Path)
    ap.add_argument("--adapter", required=True)
    args = ap.parse_args()
    order = {"f16": 0, "q8_0": 1, "q4_0": 2}
    shape_order = {"tiny": 0, "7b-2l": 1, "7b-8l": 2, "7b": 3}
    runs = {p.name.rsplit(".", 2)[0] for p in args.dir.glob("*.vulkan.json")}
    runs = sorted(runs, key=lambda t: (shape_order.get(t.split(".")[0], 9), order.get(t.split(".")[1], 3), t))
    print(f"adapter: {args.adapter}\n")
    print("Fraction: of the FMA peak for pp, of the copy bandwidth for tg (limits measured by "
          "ragdrive's bench in the same run, listed below the table). RSS: ragdrive's peak once "
          "the weights are loaded / its fraction of the limit (weights x 1.3 + 1 GB on CPU and integrated adapters, "
          "x 0.3 + 1 GB on discrete ones), "
          "and the peak over the whole bench, in GiB.\n")
    print("| model | weights | test | ragdrive t/s | llama.cpp Vulkan t/s | llama.cpp CPU t/s "
          "| ragdrive / Vulkan | ragdrive fraction | Vulkan fraction | ragdrive RSS loaded / of limit / peak |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    limits = []
    for tag in runs:
        shape, fmt = tag.split(".")
        ours = ragdrive_run(args.dir / f"{tag}.ragdrive.json")
        vk = llama_rates(args.dir / f"{tag}.vulkan.json", args.adapter)
        cpu = llama_rates(args.dir / f"{tag}.cpu.json")
        if ours is not None:
            limits.append((tag, ours["limits"], ours["reps"], ours["storage"]))
        for test in sorted(vk, key=lambda t: (t[:2] != "pp", t)):
            a = None if ours is None else ours["rates"].get(test)
            b = vk.get(test)
            ratio = "n/a" if a is None or not b or not b[0] else f"{a[0] / b[0]:.2f}"
            rss = "n/a" if ours is None else f"{gib(ours['rss'][0])} / {ours['rss'][1]:.2f} / {gib(ours['rss'][2])}"
            print(f"| {shape} | {fmt} | {test} | {rate_cell(a)} | {rate_cell(b)} | {rate_cell(cpu.get(test))} "
                  f"| {ratio} | {frac(ours, test, a)} | {frac(ours, test, b)} | {rss} |")
    print("\nLimits measured by each ragdrive run (copy GB/s; the weight-read peak, GB/s read by a kernel "
          "that only reads weight words, where ragdrive's bench measures it; FMA GFLOPS), and its repetitions:\n")
    for tag, lim, reps, storage in limits:
        reads = lim.get("weight_read_gb_per_s")
        reads = f", weight reads {reads:.2f} GB/s (from a {storage})" if reads else ""
        print(f"- {tag}: copy {lim['copy_gb_per_s']:.2f} GB/s{reads}, {lim['fma_gflops']:.2f} GFLOPS, reps {reps}")


if __name__ == "__main__":
    main()
