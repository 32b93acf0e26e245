#!/usr/bin/env bash
# The main job on the built-in tools: set up, describe and draw the built-in hammer, build the default
# dataset (sweeps of the hammer and the pencil, ~600 variants, ten MuJoCo trials each), train the thesis'
# predictors HO, HP+I and HP-I on it into the model registry, and score the three built-in tools.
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
.venv/bin/affordance train --dataset default
for tool in hammer pencil fryingpan; do
  .venv/bin/affordance score "$tool"
done
