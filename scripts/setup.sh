#!/usr/bin/env bash
# Idempotent set-up: Debian package for open3d, a virtual environment in .venv,
# the CPU build of torch (pinned first so nothing pulls a CUDA build), then this package.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV="${RANGER_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"
TORCH_PIN="torch==2.13.0"

need_apt() { ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; }
if need_apt; then
  echo "[setup] installing libusb-1.0-0 (needed by open3d)" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq >&2
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0 >&2
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating virtual environment $VENV" >&2
  "$PY" -m venv "$VENV"
fi
VPY="$VENV/bin/python"

# Node >= 22.19 and the MCP Inspector CLI for the protocol tests (the machine's Node is 20)
NODE_PINS="node@22.23.3 @modelcontextprotocol/inspector@2.12.0"
node_stamp="$ROOT/.node/.stamp"
if [ ! -f "$node_stamp" ] || [ "$(cat "$node_stamp")" != "$NODE_PINS" ]; then
  if ! command -v npm >/dev/null 2>&1; then
    echo "[setup] installing npm (for the MCP Inspector)" >&2
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq npm >&2
  fi
  echo "[setup] installing $NODE_PINS into .node/" >&2
  mkdir -p "$ROOT/.node"
  # shellcheck disable=SC2086
  npm install --prefix "$ROOT/.node" --no-audit --no-fund --silent $NODE_PINS >&2
  echo "$NODE_PINS" > "$node_stamp"
fi

stamp="$VENV/.ranger-setup-stamp"
want="$(sha256sum pyproject.toml scripts/setup.sh scripts/constraints.txt | sha256sum | cut -c1-16)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
"$VPY" -m pip install -q --upgrade pip >&2
if ! "$VPY" -c 'import torch' 2>/dev/null; then
  echo "[setup] installing $TORCH_PIN (CPU build)" >&2
  "$VPY" -m pip install -q "$TORCH_PIN" >&2
fi
echo "[setup] installing ranger-mcp and its dependencies" >&2
# the exact versions resolved on 2026-12-21, which that day's figures used (scripts/constraints.txt)
"$VPY" -m pip install -q -c scripts/constraints.txt -e ".[dev]" >&2
echo "$want" > "$stamp"
