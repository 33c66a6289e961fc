#!/usr/bin/env bash
# Sets up everything clue-drake needs on a fresh Debian/Ubuntu machine, idempotently:
# system packages (Mesa's GL/GLX and EGL for Drake's renderers, Xvfb for a display where
# there is none, graphviz for diagram graphs), a virtual environment in .venv and the
# package with its extras.
# Fast when already done: each step checks before it acts.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(libegl1 libegl-mesa0 libgl1 libglx-mesa0 libgl1-mesa-dri xvfb xauth libgomp1
              libusb-1.0-0 graphviz)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "[setup] installing system packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $($PY --version)"
  "$PY" -m venv .venv
  .venv/bin/pip install -q --upgrade pip
fi

# Reinstall only when the project's declared dependencies change.
EXTRAS=${CLUE_DRAKE_EXTRAS:-test}
stamp=".venv/.clue_drake-${EXTRAS}.stamp"
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[setup] installing clue_drake[$EXTRAS] into .venv"
  # torch first, pinned, so no other package pulls a multi-GB CUDA build.
  if [ "$EXTRAS" != "core" ]; then .venv/bin/pip install -q "torch==2.13.0"; fi
  if [ "$EXTRAS" = "core" ]; then spec="."; else spec=".[$EXTRAS]"; fi
  .venv/bin/pip install -q -e "$spec"
  echo "$want" > "$stamp"
fi
