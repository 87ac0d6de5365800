"""ggml's q8_0 / q4_0 blocks of a small random matrix, made by gguf-py's quantiser (the
numpy port of ggml-quants.c's `quantize_row_q8_0_ref` / `quantize_row_q4_0_ref`), for
kernels-tests/quant.rs to compare ragdrive's quantiser with byte for byte.

Run by hand (needs numpy and llama.cpp's gguf-py on PYTHONPATH):
    PYTHONPATH=.../llama.cpp/gguf-py python3 tools/fixtures_quant/generate.py
Writes fixtures/quant/blocks.safetensors: `x` f32 [rows, 96], `q8_0` u8 [rows, 3 * 34],
`q4_0` u8 [rows, 3 * 18] (per block: f16 scale little-endian, then the quants)."""

import json
import os
import struct

import numpy as np
from gguf.constants import GGMLQuantizationType
from gguf.quants import quantize

COLS = 96


def matrix() -> np.ndarray:
    rng = np.random.default_rng(20261216)
    rows = [
        rng.standard_normal(COLS),  # typical weights
        rng.standard_normal(COLS) * 1e-3,  # small scales: subnormal-adjacent f16 d
        rng.standard_normal(COLS) * 300.0,  # large scales
        np.zeros(COLS),  # all-zero blocks: d = 0
        np.concatenate([np.zeros(32), rng.standard_normal(64)]),  # one zero block
    ]
    # A tie of +1.5 and -1.5 in every block (q4_0 takes the first as `max`), each order.
    tie = rng.standard_normal(COLS) * 0.1
    tie[[3, 40, 70]], tie[[20, 50, 90]] = 1.5, -1.5
    rows.append(tie)
    tie2 = -tie
    rows.append(tie2)
    # Evenly spaced values, many on rounding boundaries of x / d.
    steps = np.arange(COLS, dtype=np.float64) - COLS / 2
    rows.append(steps / 2.0)
    rows.append(steps / 16.0)
    rows.extend(rng.uniform(-1.0, 1.0, (27, COLS)))
    return np.stack(rows).astype(np.float32)


def write_safetensors(path: str, tensors: dict) -> None:
    header, blobs, offset = {}, [], 0
    for name, array in tensors.items():
        data = array.tobytes()
        dtype = {np.float32: "F32", np.uint8: "U8"}[array.dtype.type]
        header[name] = {"dtype": dtype, "shape": list(array.shape), "data_offsets": [offset, offset + len(data)]}
        blobs.append(data)
        offset += len(data)
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + b"".join(blobs))


def main() -> None:
    x = matrix()
    tensors = {"x": x}
    for name, qtype in [("q8_0", GGMLQuantizationType.Q8_0), ("q4_0", GGMLQuantizationType.Q4_0)]:
        tensors[name] = np.ascontiguousarray(quantize(x, qtype)).astype(np.uint8)
    out = os.path.join(os.path.dirname(__file__), "..", "..", "fixtures", "quant", "blocks.safetensors")
    write_safetensors(out, tensors)
    print({k: v.shape for k, v in tensors.items()})


if __name__ == "__main__":
    main()
