#!/usr/bin/env bash
# Installs the Debian 12 packages this project builds and runs with.
# Usage: sudo bash deploy/install-deps.sh   (root: no sudo needed)
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends \
  build-essential cmake ninja-build pkg-config \
  libeigen3-dev libboost-dev libopencv-dev \
  libprotobuf-dev protobuf-compiler \
  libfastrtps-dev libfastcdr-dev fastddsgen fastdds-tools \
  libcli11-dev libspdlog-dev nlohmann-json3-dev \
  libgtest-dev libgmock-dev libbenchmark-dev \
  python3 python3-matplotlib python3-numpy \
  clang-14 libclang-rt-14-dev libfuzzer-14-dev \
  iproute2 procps >/dev/null
echo "install-deps: done"
