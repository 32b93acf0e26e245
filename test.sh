#!/usr/bin/env bash
# The whole test suite, with its own set-up.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/setup.sh
exec .venv/bin/python -m pytest "$@"
