#!/usr/bin/env bash
# Creates /opt/lbenv: a Python environment in which the pip package `languagebind`
# (LanguageBind's own modeling code, packaged with compatibility shims) imports.
#
# `languagebind` 0.1.0 declares transformers>=4.40,<5, while /opt/refenv carries
# transformers 5.x for the other generators. So /opt/lbenv is a separate venv that
# reuses /opt/refenv's torch/numpy/safetensors through a .pth file (no second torch
# download) and pins its own transformers 4.46.3 and friends in front of them.
set -euo pipefail

PY=${PY:-/root/.pyenv/versions/3.11.7/bin/python3}
ENV=${LBENV:-/opt/lbenv}
REFENV_SITE=${REFENV_SITE:-/opt/refenv/lib/python3.11/site-packages}

"$PY" -m venv "$ENV"
echo "$REFENV_SITE" > "$ENV/lib/python3.11/site-packages/zz_refenv.pth"
"$ENV/bin/pip" install -q "transformers==4.46.3" "huggingface_hub<1.0" "tokenizers<0.21" "einops==0.8.2"
# --no-deps: the package's extras (decord, torchvision, ...) serve only its video
# file processors, which the generator does not import; peft is imported at the top of
# modeling_video.py and needs accelerate.
"$ENV/bin/pip" install -q --no-deps "languagebind==0.1.0" "peft==0.13.2" "accelerate==1.1.1"
"$ENV/bin/python" -c "import transformers, languagebind.video.modeling_video" 2>/dev/null \
  || echo "note: importing the languagebind package root needs torchvision; the generator bypasses it"
echo "ready: $ENV"
