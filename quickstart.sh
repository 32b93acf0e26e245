#!/usr/bin/env bash
# The main job on the built-in tools: set up, describe and draw the built-in hammer, build the default
# dataset (sweeps of the hammer and the pencil, ~600 variants, ten MuJoCo trials each), train the thesis'
# predictors HO, HP+I and HP-I on it into the model registry, and score the three built-in tools.
# The store is the CLI's own default ($AFFORDANCE_HOME, else ~/.affordance), so a new shell's `affordance`
# finds what the quickstart built; Prefect's state follows PREFECT_HOME (default ~/.prefect), as for the CLI.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/setup.sh
export AFFORDANCE_HOME="${AFFORDANCE_HOME:-$HOME/.affordance}"
mkdir -p "$AFFORDANCE_HOME"
echo "quickstart: store $AFFORDANCE_HOME (the affordance command's default; export AFFORDANCE_HOME=... for another)"
.venv/bin/affordance info hammer
.venv/bin/affordance show hammer --out "$AFFORDANCE_HOME/hammer.png"
.venv/bin/affordance generate --base hammer --base pencil --method sweep --dataset default
.venv/bin/affordance dataset info default
.venv/bin/affordance train --dataset default
for tool in hammer pencil fryingpan; do
  .venv/bin/affordance score "$tool"
done
.venv/bin/affordance simulate spatula --task lifting_pancake
if [ "$AFFORDANCE_HOME" = "$HOME/.affordance" ]; then
  echo "quickstart: done; 'source .venv/bin/activate', and every affordance command finds this store"
else
  echo "quickstart: done; 'source .venv/bin/activate' and 'export AFFORDANCE_HOME=$AFFORDANCE_HOME' to use this store"
fi
