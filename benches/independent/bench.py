#!/usr/bin/env python3
"""ragdrive beside llama.cpp (Vulkan on the same adapter, and its CPU backend) on weights
this harness makes itself (weights.py): a second harness for the comparison, sharing no code
with benches/peer/. See README.md beside this file.

  python3 benches/independent/bench.py --ragdrive target/release/ragdrive \
      --shapes tiny,7b-2l --formats f16,q8_0,q4_0 -p 512 -n 32

Prints the consistency check (weight bytes each engine holds, per format) and one markdown
table; every engine's raw output is kept under --out/results.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import gguf

import weights

LLAMA_BIN = Path("/work/scratch-bench/peer/build-vulkan/bin")
FORMATS = ("f16", "q8_0", "q4_0")
# one 7B-shaped pp512 takes minutes on lavapipe
DEFAULT_REPS = {"tiny": 3, "7b-2l": 1}


@dataclass
class Rate:
    """Tokens/s of one test: median and standard deviation over the timed runs."""

    median: float
    stddev: float

    def cell(self) -> str:
        return f"{self.median:.2f} ± {self.stddev:.2f}"


class RunError(RuntimeError):
    pass


def run(cmd: list[str], env: dict[str, str], log: Path) -> str:
    """Runs cmd, keeps its stderr in log, returns its stdout; fails with stderr's tail."""
    p = subprocess.run(cmd, env={**os.environ, **env}, capture_output=True, text=True)
    log.write_text(p.stderr)
    if p.returncode != 0:
        tail = "\n".join(p.stderr.strip().splitlines()[-15:])
        raise RunError(f"{' '.join(cmd)} exited {p.returncode}:\n{tail}")
    return p.stdout


def quantized(f16: Path, fmt: str, pure: bool, log: Path) -> Path:
    """The GGUF of fmt, made from the f16 GGUF with llama-quantize unless it exists."""
    if fmt == "f16":
        return f16
    out = f16.with_name(f"{fmt}{'-pure' if pure else ''}.gguf")
    if not out.exists():
        cmd = [str(LLAMA_BIN / "llama-quantize")] + (["--pure"] if pure else [])
        run(cmd + [str(f16), str(out), fmt.upper()], {}, log)
    return out


def gguf_bytes(path: Path) -> tuple[int, int, dict[str, int]]:
    """(bytes of every tensor, bytes of the matrices one decode step reads: the 2-D tensors
    but the embedding table, tensor count per ggml type) from gguf-py's reader."""
    total = matrices = 0
    types: dict[str, int] = {}
    for t in gguf.GGUFReader(str(path)).tensors:
        total += t.n_bytes
        if len(t.shape) == 2 and t.name != "token_embd.weight":
            matrices += t.n_bytes
        types[t.tensor_type.name] = types.get(t.tensor_type.name, 0) + 1
    return total, matrices, types


def ragdrive(binary: str, hf: Path, fmt: str, p: int, n: int, reps: int, res: Path) -> dict:
    cmd = [binary, "bench", "--model", str(hf), "--weights", fmt,
           "-p", str(p), "-n", str(n), "--reps", str(reps), "--json"]
    out = run(cmd, {"RAGDRIVE_ADAPTER": "0"}, res.with_suffix(".err"))
    res.write_text(out)
    j = json.loads(out)
    if j["weights"] != fmt or j["pp_tokens"] != p or j["tg_tokens"] != n or j["reps"] != reps:
        raise RunError(f"{res}: ran {j['weights']} pp{j['pp_tokens']} tg{j['tg_tokens']} x{j['reps']}")
    return j


def ragdrive_rates(j: dict) -> dict[str, Rate]:
    return {
        f"pp{j['pp_tokens']}": Rate(j["pp_tokens_per_s"], j["pp_stddev"]),
        f"tg{j['tg_tokens']}": Rate(j["tg_tokens_per_s"], j["tg_stddev"]),
    }


def llama_bench(model: Path, gpu: bool, p: int, n: int, reps: int, res: Path) -> list[dict]:
    """llama-bench on Vulkan device 0 (gpu) or on no Vulkan device (its CPU backend)."""
    cmd = [str(LLAMA_BIN / "llama-bench"), "-m", str(model), "-p", str(p), "-n", str(n),
           "-r", str(reps), "-ngl", "99" if gpu else "0", "-o", "json"]
    out = run(cmd, {"GGML_VK_VISIBLE_DEVICES": "0" if gpu else ""}, res.with_suffix(".err"))
    res.write_text(out)
    rows = json.loads(out)
    for r in rows:
        if gpu and "llvmpipe" not in r["gpu_info"]:
            raise RunError(f"{res}: llama-bench ran on {r['gpu_info']!r}, not llvmpipe")
        if not gpu and r["gpu_info"]:
            raise RunError(f"{res}: the CPU run found a GPU: {r['gpu_info']!r}")
    return rows


def llama_rates(rows: list[dict]) -> dict[str, Rate]:
    """Median of samples_ts (llama-bench's own avg_ts is a mean; ragdrive reports medians)."""
    rates = {}
    for r in rows:
        test = f"pp{r['n_prompt']}" if r["n_gen"] == 0 else f"tg{r['n_gen']}"
        s = r["samples_ts"]
        rates[test] = Rate(statistics.median(s), statistics.stdev(s) if len(s) > 1 else 0.0)
    return rates


def ratio(a: int, b: int) -> str:
    return f"{a / b:.4f}" if b else "n/a"


def consistency(shape: str, fmt: str, rd: dict, gguf_path: Path, vk: list[dict]) -> list[str]:
    """Lines comparing what the two engines hold for one format; the shape's parameter
    count is computed from weights.SHAPES, not read from either engine."""
    s = weights.SHAPES[shape]
    total, matrices, types = gguf_bytes(gguf_path)
    lines = [
        f"- {shape} {fmt}: GGUF tensor types {', '.join(f'{k} x{v}' for k, v in sorted(types.items()))}",
        f"  - decode matrices: ragdrive weight_bytes {rd['weight_bytes']}, GGUF {matrices},"
        f" ratio {ratio(rd['weight_bytes'], matrices)}",
        f"  - all weights: ragdrive loaded_weight_bytes {rd['loaded_weight_bytes']}, GGUF {total},"
        f" ratio {ratio(rd['loaded_weight_bytes'], total)}",
        f"  - llama-bench model_size {vk[0]['model_size']} (GGUF {total}), model_n_params"
        f" {vk[0]['model_n_params']} (shape {s.params()})",
    ]
    if rd["layers"] != s.layers or rd["hidden_size"] != s.hidden:
        lines.append(f"  - MISMATCH: ragdrive ran {rd['layers']} layers of {rd['hidden_size']}")
    if vk[0]["model_n_params"] != s.params() or vk[0]["model_size"] != total:
        lines.append("  - MISMATCH: llama-bench's model is not the GGUF written here")
    return lines


def loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ragdrive", required=True, help="the ragdrive binary to measure")
    ap.add_argument("--out", type=Path, default=Path("/work/scratch-indep"),
                    help="models go to OUT/models, raw outputs to OUT/results")
    ap.add_argument("--shapes", default="tiny,7b-2l")
    ap.add_argument("--formats", default=",".join(FORMATS))
    ap.add_argument("-p", type=int, default=512, help="prompt tokens (pp test)")
    ap.add_argument("-n", type=int, default=32, help="generated tokens (tg test)")
    ap.add_argument("--reps", type=int, help="timed runs per test [default: 3 tiny, 1 7b-2l]")
    ap.add_argument("--pure", action="store_true",
                    help="llama-quantize --pure: every matrix in the format (by default it "
                         "keeps output.weight in Q6_K for q4_0)")
    ap.add_argument("--models-only", action="store_true", help="write and check the models, run nothing")
    a = ap.parse_args()
    shapes = a.shapes.split(",")
    formats = a.formats.split(",")
    for s in shapes:
        if s not in weights.SHAPES:
            ap.error(f"unknown shape {s!r}: one of {', '.join(weights.SHAPES)}")
    for f in formats:
        if f not in FORMATS:
            ap.error(f"unknown format {f!r}: one of {', '.join(FORMATS)}")

    res_dir = a.out / "results"
    res_dir.mkdir(parents=True, exist_ok=True)
    models = {s: weights.make(a.out / "models", s) for s in shapes}
    if a.models_only:
        return 0

    load_start = loadavg()
    adapters, rows, checks = set(), [], []
    for s in shapes:
        reps = a.reps or DEFAULT_REPS[s]
        hf, f16 = models[s]
        for f in formats:
            tag = f"{s}.{f}{'-pure' if a.pure else ''}"
            print(f"== {tag}: quantize / ragdrive / llama.cpp Vulkan / llama.cpp CPU "
                  f"(load {loadavg()})", file=sys.stderr, flush=True)
            g = quantized(f16, f, a.pure, res_dir / f"{tag}.quantize.err")
            rd = ragdrive(a.ragdrive, hf, f, a.p, a.n, reps, res_dir / f"{tag}.ragdrive.json")
            vk = llama_bench(g, True, a.p, a.n, reps, res_dir / f"{tag}.vulkan.json")
            cpu = llama_bench(g, False, a.p, a.n, reps, res_dir / f"{tag}.cpu.json")
            adapters.add(rd["adapter"])
            if "llvmpipe" not in rd["adapter"]:
                raise RunError(f"ragdrive ran on {rd['adapter']!r}, not llama.cpp's llvmpipe")
            checks += consistency(s, f, rd, g, vk)
            r, v, c = ragdrive_rates(rd), llama_rates(vk), llama_rates(cpu)
            for test in r:
                rows.append(f"| {s} | {f} | {test} | {r[test].cell()} | {v[test].cell()} | "
                            f"{c[test].cell()} | {r[test].median / v[test].median:.2f} |")

    print(f"adapter: {', '.join(sorted(adapters))}; ragdrive {a.ragdrive}; load average "
          f"(1, 5, 15 min) at start {load_start}, at end {loadavg()}\n")
    print("Weight bytes each engine holds (ragdrive's JSON against gguf-py's reader):\n")
    print("\n".join(checks) + "\n")
    print("Tokens/s, median ± standard deviation of the timed runs:\n")
    print("| model | weights | test | ragdrive t/s | llama.cpp Vulkan t/s | llama.cpp CPU t/s | ragdrive / Vulkan |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except RunError as e:
        sys.exit(f"error: {e}")
