"""torch.save twins of committed safetensors fixtures, for ragdrive's `.bin` reader.

Run by hand (never by tests or CI) with torch and safetensors installed:

    python tools/fixtures_torch/generate.py

Writes `fixtures/torch_bin/` anew (each twin's tensors are the safetensors fixture's, bit for
bit; the configs and tokenizer files are copied):
- `llama-f32/`: fixtures/llama/f32-gqa as one `pytorch_model.bin`, f32 (torch.save of the
  state dict, as transformers' `save_pretrained(safe_serialization=False)` writes one shard);
- `llama-bf16-sharded/`: fixtures/llama/bf16-tied in bf16 shards `pytorch_model-0000i-of-0000n.bin`
  with `pytorch_model.bin.index.json`, split by huggingface_hub's
  `split_torch_state_dict_into_shards` and indexed as transformers 4 `save_pretrained` does;
- `original/`: fixtures/video_llava/original (decoder + projector) and its `video_tower/`, whose
  tensors are views into shared storages: each layer's q/k/v weights are slices of one fused
  [3 * width, width] storage (contiguous views at an offset) and every fc2 weight is the
  transpose of a contiguous [in, out] storage (a non-contiguous view);
- `retriever/`: fixtures/retriever/tiny's `retriever.safetensors` as `retriever.bin`, with its
  `retriever.json`;
- `zip64.bin`: fixtures/llama/bf16-tied's first shard rewritten by Python's zipfile with its
  zip64 threshold lowered to 4 bytes, so that the sizes, offsets and the end record are zip64
  ones (torch writes those past 4 GiB; torch.load reads this file back);
- `bad/malicious/pytorch_model.bin`: a zip whose data.pkl calls `os.system` through
  GLOBAL + REDUCE (pickle writes it as `posix.system`), with the llama-f32 config;
- `bad/storage-size.bin`: a torch.save file whose storage `data/0` lost its last 4 bytes.
Every twin is read back with `torch.load(weights_only=True)` and compared with its source.
"""

import io
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import torch
from huggingface_hub import split_torch_state_dict_into_shards
from safetensors.torch import load_file

ROOT = Path(__file__).resolve().parents[2]
FIX = ROOT / "fixtures"
OUT = FIX / "torch_bin"
COPIED = ["config.json", "generation_config.json", "tokenizer.json", "tokenizer_config.json"]
# What the malicious pickle would run; the tests check that it never appears.
MARKER = "/tmp/ragdrive-torch-bin-pwned"


def put(z, name, data):
    """A stored member with a fixed timestamp, so that reruns give the same bytes."""
    z.writestr(zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0)), data)


def safetensors_dir(src):
    """Every tensor of a fixture directory's model*.safetensors, by name, sorted."""
    tensors = {}
    for f in sorted(src.glob("model*.safetensors")):
        tensors.update(load_file(f))
    return dict(sorted(tensors.items()))


def copy_configs(src, dst):
    dst.mkdir(parents=True)
    for name in COPIED:
        if (src / name).exists():
            shutil.copy(src / name, dst / name)


def check(path, want):
    got = torch.load(path, weights_only=True)
    assert list(got) == list(want), path
    for k, v in want.items():
        assert got[k].dtype == v.dtype and torch.equal(got[k], v), (path, k)


def single(src, dst, shared_views=None):
    copy_configs(src, dst)
    sd = safetensors_dir(src)
    saved = shared_views(sd) if shared_views else sd
    torch.save(saved, dst / "pytorch_model.bin")
    check(dst / "pytorch_model.bin", sd)


def sharded(src, dst, max_shard_size):
    copy_configs(src, dst)
    sd = safetensors_dir(src)
    split = split_torch_state_dict_into_shards(sd, filename_pattern="pytorch_model{suffix}.bin", max_shard_size=max_shard_size)
    assert split.is_sharded
    for file, names in split.filename_to_tensors.items():
        shard = {n: sd[n] for n in names}
        torch.save(shard, dst / file)
        check(dst / file, shard)
    index = {"metadata": split.metadata, "weight_map": split.tensor_to_filename}
    (dst / "pytorch_model.bin.index.json").write_text(json.dumps(index, indent=2, sort_keys=True) + "\n")


def tower_views(sd):
    """q/k/v weights as slices of one fused storage, fc2 weights as transposed views."""
    out = dict(sd)
    layers = sorted({k.split(".")[3] for k in sd if ".layers." in k})
    for i in layers:
        attn = f"vision_model.encoder.layers.{i}.self_attn"
        names = [f"{attn}.{p}_proj.weight" for p in "qkv"]
        fused = torch.cat([sd[n] for n in names]).contiguous()
        rows = sd[names[0]].shape[0]
        for j, n in enumerate(names):
            out[n] = fused[j * rows:(j + 1) * rows]
            assert out[n].storage_offset() == j * rows * fused.shape[1]
        fc2 = f"vision_model.encoder.layers.{i}.mlp.fc2.weight"
        out[fc2] = sd[fc2].t().contiguous().t()
        assert not out[fc2].is_contiguous()
    return out


def malicious(dst):
    dst.mkdir(parents=True)
    shutil.copy(FIX / "llama" / "f32-gqa" / "config.json", dst / "config.json")

    class Payload:
        def __reduce__(self):
            import os

            return (os.system, (f"touch {MARKER}",))

    code = pickle.dumps(Payload(), protocol=2)
    assert b"system" in code
    with zipfile.ZipFile(dst / "pytorch_model.bin", "w", zipfile.ZIP_STORED) as z:
        put(z, "archive/data.pkl", code)
        put(z, "archive/byteorder", "little")
        put(z, "archive/version", "3\n")


def retriever(src, dst):
    dst.mkdir(parents=True)
    shutil.copy(src / "retriever.json", dst / "retriever.json")
    sd = load_file(src / "retriever.safetensors")
    torch.save(sd, dst / "retriever.bin")
    check(dst / "retriever.bin", sd)


def zip64(src, path):
    limit, count = zipfile.ZIP64_LIMIT, zipfile.ZIP_FILECOUNT_LIMIT
    zipfile.ZIP64_LIMIT, zipfile.ZIP_FILECOUNT_LIMIT = 4, 2
    try:
        with zipfile.ZipFile(src) as z, zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as dst:
            for info in z.infolist():
                put(dst, info.filename, z.read(info))
    finally:
        zipfile.ZIP64_LIMIT, zipfile.ZIP_FILECOUNT_LIMIT = limit, count
    data = path.read_bytes()
    assert b"PK\x06\x06" in data and b"PK\x06\x07" in data, "zip64 end record and locator"
    check(path, torch.load(src, weights_only=True))


def storage_size(path):
    buf = io.BytesIO()
    torch.save({"w": torch.arange(6, dtype=torch.float32).reshape(2, 3)}, buf)
    with zipfile.ZipFile(buf) as src, zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            data = src.read(info)
            put(dst, info.filename, data[:-4] if info.filename.endswith("/data/0") else data)


def main():
    torch.manual_seed(0)
    if OUT.exists():
        shutil.rmtree(OUT)
    single(FIX / "llama" / "f32-gqa", OUT / "llama-f32")
    sharded(FIX / "llama" / "bf16-tied", OUT / "llama-bf16-sharded", "40KB")
    single(FIX / "video_llava" / "original", OUT / "original")
    single(FIX / "video_llava" / "original" / "video_tower", OUT / "original" / "video_tower", tower_views)
    retriever(FIX / "retriever" / "tiny", OUT / "retriever")
    zip64(OUT / "llama-bf16-sharded" / "pytorch_model-00004-of-00004.bin", OUT / "zip64.bin")
    malicious(OUT / "bad" / "malicious")
    storage_size(OUT / "bad" / "storage-size.bin")
    meta = {"torch": torch.__version__.split("+")[0]}
    (OUT / "versions.json").write_text(json.dumps(meta, indent=2) + "\n")


if __name__ == "__main__":
    main()
