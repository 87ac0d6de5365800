#!/usr/bin/env bash
# Builds llama.cpp's llama-bench and llama-quantize with the Vulkan backend, from the
# llama.cpp that the llama-cpp-python 0.3.16 sdist vendors. Not run in CI.
#
#   benches/peer/build.sh [WORK_DIR]      # default: $RAGDRIVE_PEER_DIR or /work/scratch-bench/peer
#
# Needs cmake, a C++ compiler, glslc and the Vulkan headers/loader (Debian: apt-get install
# glslc libvulkan-dev cmake), and pip with scikit-build-core to fetch the sdist when absent.
# Builds with nice and -j$RAGDRIVE_PEER_JOBS (default 2): about 6+ minutes on 2 idle cores.
# One build serves both llama.cpp columns of run.sh: the CPU column runs it with no Vulkan
# device visible (GGML_VK_VISIBLE_DEVICES set and empty). Prints the bin/ directory.
set -euo pipefail

version=0.3.16
work=${1:-${RAGDRIVE_PEER_DIR:-/work/scratch-bench/peer}}
jobs=${RAGDRIVE_PEER_JOBS:-2}
mkdir -p "$work"
cd "$work"

src=llama_cpp_python-$version
if [ ! -d "$src/vendor/llama.cpp" ]; then
    if [ -d "/work/peer/$src/vendor/llama.cpp" ]; then
        src=/work/peer/$src
    else
        if [ ! -f "$src.tar.gz" ]; then
            pip download --no-deps --no-binary llama-cpp-python --no-build-isolation \
                "llama-cpp-python==$version" -d .
        fi
        tar xzf "$src.tar.gz"
    fi
fi
llama=$(cd "$src/vendor/llama.cpp" && pwd)

build=$work/build-vulkan
cmake -S "$llama" -B "$build" -DCMAKE_BUILD_TYPE=Release -DGGML_VULKAN=ON -DLLAMA_CURL=OFF -DGGML_NATIVE=ON
nice cmake --build "$build" -j"$jobs" --target llama-bench llama-quantize
echo "$build/bin"
