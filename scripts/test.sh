#!/usr/bin/env bash
# The test suite on a fresh machine: set up (idempotent), then run pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m pytest "$@"
