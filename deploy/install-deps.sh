#!/usr/bin/env bash
# Installs the Debian 12 packages this project builds and runs with.
# Usage: sudo bash deploy/install-deps.sh [--build-only]
#   (no option)   everything: build, tests, fuzzing (clang), plots, the
#                 network-namespace testbed and the container tests (podman)
#   --build-only  what building the binaries needs (docker/Dockerfile's build stage)
set -euo pipefail
mode=${1:-all}
if [[ $mode != all && $mode != --build-only ]]; then
  echo "usage: $0 [--build-only]" >&2
  exit 2
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
build=(build-essential cmake ninja-build pkg-config
  libeigen3-dev libboost-dev libopencv-dev libpng-dev
  libprotobuf-dev protobuf-compiler
  libfastrtps-dev libfastcdr-dev fastddsgen fastdds-tools
  libcli11-dev libspdlog-dev nlohmann-json3-dev libwebsocketpp-dev libzstd-dev zlib1g-dev)
rest=(libgtest-dev libgmock-dev libbenchmark-dev
  python3 python3-matplotlib python3-numpy
  clang-14 libclang-rt-14-dev libfuzzer-14-dev
  iproute2 procps openssl nftables stress-ng
  podman runc debootstrap podman-compose
  chromium curl)
pkgs=("${build[@]}")
if [[ $mode == all ]]; then
  pkgs+=("${rest[@]}")
  # The live view's tests run npm clients (tests/view): Debian's Node.js and npm,
  # unless a Node.js is installed already (NodeSource's bundles its own npm).
  command -v node > /dev/null || pkgs+=(nodejs)
  command -v npm > /dev/null || pkgs+=(npm)
fi
echo "install-deps: apt-get update..."
$SUDO apt-get update -qq
echo "install-deps: installing ${#pkgs[@]} packages ($mode; a few minutes on a fresh machine; each one is named as it is set up)"
# Only apt's "Setting up" lines are shown; with pipefail a failing apt-get
# still fails the script (the filter itself never does).
$SUDO apt-get install -y -q --no-install-recommends "${pkgs[@]}" 2>&1 |
  { grep --line-buffered '^Setting up' | cut -d' ' -f3 || true; }
echo "install-deps: done"
