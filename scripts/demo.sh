#!/usr/bin/env bash
# The main job on a fresh machine: set up (idempotent), then run the demo on the built-in simulator.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/ranger demo "$@"
