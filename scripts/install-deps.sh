#!/usr/bin/env bash
# Installs the Debian 12 packages meso builds and tests with, only those that are missing.
# Run as root (or with sudo available). Safe to run again.
set -euo pipefail
pkgs=(build-essential cmake ninja-build pkg-config ccache
      libtbb-dev libglm-dev libstb-dev libassimp-dev libopenexr-dev
      libcli11-dev nlohmann-json3-dev libgtest-dev libgmock-dev libbenchmark-dev
      assimp-testmodels glslang-tools ffmpeg
      libepoxy-dev libegl-dev libegl-mesa0 libgl1-mesa-dri libglfw3-dev libimgui-dev xvfb xauth zlib1g-dev
      libopenvdb-dev libnanovdb-dev libboost-dev)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "meso: installing ${missing[*]}"
sudo_=""
[ "$(id -u)" -ne 0 ] && sudo_="sudo"
$sudo_ apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo_ apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
