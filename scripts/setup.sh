#!/usr/bin/env bash
# Installs the Debian 12 packages stereoisp builds and runs with, if any is missing.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config
  libopencv-dev libopencv-contrib-dev libzmq3-dev cppzmq-dev libprotobuf-dev protobuf-compiler
  libspdlog-dev libv4l-dev libcamera-dev libsystemd-dev zlib1g-dev libtorch-dev libdnnl-dev
  libraw-dev libtiff-dev libcpp-httplib-dev libcamera-ipa chromium chromium-driver
  libgtest-dev libgmock-dev libbenchmark-dev clang libclang-rt-14-dev
  systemd dpkg-dev
  python3 python3-zmq python3-protobuf
)

missing=()
for package in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$package")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi

sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
echo "setup: installing ${missing[*]}"
$sudo apt-get update
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y --no-install-recommends "${missing[@]}"
