#!/usr/bin/env bash
# Install the system libraries MuJoCo's headless EGL rendering needs, where they are missing.
set -euo pipefail
if ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1' && ldconfig -p | grep -q 'libGL.so.1' \
   && ls /usr/lib/*/dri/swrast_dri.so /usr/lib/*/dri/*_dri.so >/dev/null 2>&1; then
  exit 0
fi
pkgs="libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libgles2 libglvnd0"
echo "simglove: installing GL libraries for headless rendering: $pkgs"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends $pkgs
