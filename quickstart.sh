#!/usr/bin/env bash
# The main job on the built-in tools: set up, then describe and draw the built-in hammer.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/setup.sh
export AFFORDANCE_HOME="${AFFORDANCE_HOME:-$PWD/affordance_home}"
mkdir -p "$AFFORDANCE_HOME"
.venv/bin/affordance info hammer
.venv/bin/affordance show hammer --out "$AFFORDANCE_HOME/hammer.png"
