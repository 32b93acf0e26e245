#!/usr/bin/env bash
# The main job on the built-in tools: set up, describe and draw the built-in hammer, then build the
# default dataset (sweeps of the hammer and the pencil, ~600 variants, ten MuJoCo trials each).
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/setup.sh
export AFFORDANCE_HOME="${AFFORDANCE_HOME:-$PWD/affordance_home}"
export PREFECT_HOME="${PREFECT_HOME:-$AFFORDANCE_HOME/prefect}"
mkdir -p "$AFFORDANCE_HOME"
.venv/bin/affordance info hammer
.venv/bin/affordance show hammer --out "$AFFORDANCE_HOME/hammer.png"
.venv/bin/affordance generate --base hammer --base pencil --method sweep --dataset default
.venv/bin/affordance dataset info default
