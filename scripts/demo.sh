#!/usr/bin/env bash
# The main job on a fresh machine: set up (idempotent), then the demo on the built-in
# simulator: a Python MCP client starts the server over stdio and finds the toilet.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python examples/find_object_stdio.py "$@"
