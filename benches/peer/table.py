#!/usr/bin/env python3
"""The markdown table of benches/peer/run.sh: reads DIR/<shape>.<format>.{ragdrive,vulkan,cpu}.json
(ragdrive bench --json, llama-bench -o json) and prints one row per (shape, format, test).
Fails when llama.cpp's Vulkan run was not on ragdrive's adapter (--adapter)."""

import argparse
import json
import sys
from pathlib import Path


def llama_rates(path, adapter=None):
    """{"pp512": t/s, "tg32": t/s} of a llama-bench JSON file; checks the GPU it ran on."""
    rates = {}
    for r in json.loads(path.read_text()):
        if adapter is not None and adapter.lower() not in r.get("gpu_info", "").lower():
            sys.exit(f"{path}: llama.cpp ran on `{r.get('gpu_info')}`, not on ragdrive's adapter `{adapter}`")
        test = f"pp{r['n_prompt']}" if r["n_prompt"] > 0 else f"tg{r['n_gen']}"
        rates[test] = r["avg_ts"]
    return rates


def ragdrive_rates(path):
    if not path.exists():
        return {}
    r = json.loads(path.read_text())
    return {f"pp{r['pp_tokens']}": r["pp_tokens_per_s"], f"tg{r['tg_tokens']}": r["tg_tokens_per_s"]}


def cell(v):
    return "n/a" if v is None else f"{v:.2f}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", type=Path)
    ap.add_argument("--adapter", required=True)
    args = ap.parse_args()
    order = {"f16": 0, "q8_0": 1, "q4_0": 2}
    runs = {p.name.rsplit(".", 2)[0] for p in args.dir.glob("*.vulkan.json")}
    runs = sorted(runs, key=lambda t: (t.split(".")[0], order.get(t.split(".")[1], 3), t))
    print(f"adapter: {args.adapter}\n")
    print("| model | weights | test | ragdrive t/s | llama.cpp Vulkan t/s | llama.cpp CPU t/s | ragdrive / Vulkan |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for tag in runs:
        shape, fmt = tag.split(".")
        ours = ragdrive_rates(args.dir / f"{tag}.ragdrive.json")
        vk = llama_rates(args.dir / f"{tag}.vulkan.json", args.adapter)
        cpu = llama_rates(args.dir / f"{tag}.cpu.json")
        for test in sorted(vk, key=lambda t: (t[:2] != "pp", t)):
            a, b = ours.get(test), vk.get(test)
            ratio = None if a is None or not b else a / b
            print(f"| {shape} | {fmt} | {test} | {cell(a)} | {cell(b)} | {cell(cpu.get(test))} | {cell(ratio)} |")


if __name__ == "__main__":
    main()
