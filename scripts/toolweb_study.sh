#!/usr/bin/env bash
# The ToolWeb study behind docs/benchmarks.md's ToolWeb evaluation table: build the broad dataset (sweeps of the three built-ins,
# Sobol designs of the three built-ins and of every ToolWeb tool with its measured mass), train our MB+IM on
# it with 5 class folds, and evaluate the thesis' three and MB+IM on ToolWeb's labelled tools.
#
#   scripts/toolweb_study.sh [OUT_DIR]        (default: reports/toolweb; store: $AFFORDANCE_HOME)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
TOOLWEB="${TOOLWEB:-../shared/data/toolweb}"
OUT="${1:-reports/toolweb}"
A=.venv/bin/affordance
$A generate --dataset default --method sweep --base hammer --base pencil
$A generate --dataset broad --method sweep --base hammer --base pencil --base fryingpan
$A generate --dataset broad --method sobol --n 128 --base hammer --base pencil --base fryingpan
bases=()
for f in "$TOOLWEB"/*_3dwh.ply; do bases+=(--base "$f"); done
$A generate --dataset broad --method sobol --n 16 --masses "$TOOLWEB/groundtruth_hammering_nail.csv" "${bases[@]}"
$A dataset info broad
$A train --dataset default
$A train --dataset broad --predictor MB+IM --folds 5
$A evaluate --tools "$TOOLWEB" --labels "$TOOLWEB/groundtruth_hammering_nail.csv" --out "$OUT" \
  --predictor HO --predictor HP+I --predictor HP-I --predictor MB+IM
