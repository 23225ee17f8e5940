#!/usr/bin/env bash
# Debian packages the project needs beyond a stock Debian 12 + Python 3.11 machine:
# EGL/Mesa for headless MuJoCo rendering (MUJOCO_GL=egl), and cmake for the interface build.
# Installs only what is missing; needs root (or sudo) the first time.
set -euo pipefail
pkgs=(cmake libegl1 libegl-mesa0 libgl1-mesa-dri python3-venv)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "setup_system: installing ${missing[*]}"
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "setup_system: need root to install ${missing[*]}" >&2; exit 1; }
  sudo_cmd=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
