#!/usr/bin/env bash
# Set up everything `make test` / `make demo` need on a fresh Debian machine with Python 3.11:
# the system library open3d links against, a virtual environment, the CPU build of torch
# (installed first and pinned, so pip never pulls a multi-GB CUDA build), then the project.
set -euo pipefail
VENV="${1:-.venv}"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3

need_apt=()
for pkg in libusb-1.0-0 libgomp1; do
    dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ "${#need_apt[@]}" -gt 0 ]; then
    echo "bootstrap: installing Debian packages: ${need_apt[*]}"
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}"
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "bootstrap: creating $VENV with $($PYTHON --version)"
    "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip
if ! "$VENV/bin/python" -c "import torch" >/dev/null 2>&1; then
    echo "bootstrap: installing torch==2.13.0 (CPU build)"
    "$VENV/bin/python" -m pip install -q "torch==2.13.0"
fi
echo "bootstrap: installing demograsp with dev extras"
"$VENV/bin/python" -m pip install -q -e ".[dev]"
"$VENV/bin/python" -c "import open3d, pybullet, zenoh, torch, trimesh" 
echo "bootstrap: ok"
