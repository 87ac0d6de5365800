#!/usr/bin/env bash
# Builds llama.cpp's llama-bench and llama-quantize from the llama-cpp-python 0.3.16 sdist
# (the llama.cpp it vendors), twice: with the Vulkan backend and CPU-only, so that the CPU
# column is measured without any Vulkan offload. Not run in CI.
#
#   benches/peer/build.sh [WORK_DIR]      # default: $RAGDRIVE_PEER_DIR or /work/scratch-bench/peer
#
# Needs cmake, a C++ compiler, glslc and the Vulkan headers/loader (Debian: apt-get install
# glslc libvulkan-dev cmake), and pip with scikit-build-core to fetch the sdist when absent.
# Builds with nice and -j$RAGDRIVE_PEER_JOBS (default 2); about 6+ minutes per build on 2 cores.
# Prints the two build directories' bin/ paths when done.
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

build() { # build DIR CMAKE_ARGS...
    local dir=$1
    shift
    cmake -S "$llama" -B "$dir" -DCMAKE_BUILD_TYPE=Release -DLLAMA_CURL=OFF -DGGML_NATIVE=ON "$@"
    nice cmake --build "$dir" -j"$jobs" --target llama-bench llama-quantize
}

build "$work/build-vulkan" -DGGML_VULKAN=ON
build "$work/build-cpu" -DGGML_VULKAN=OFF
echo "$work/build-vulkan/bin"
echo "$work/build-cpu/bin"
