#!/usr/bin/env bash
# A task's ToolWeb study (reports/TASK): the task's dataset of every ToolWeb tool people rated for it, with its
# measured mass (itself and $N Sobol variants, $TRIALS trials each: 4 and 5 unless set), our MB+IM trained on
# it with 5 family folds, and the evaluation of MB+IM, the simulator and the baselines against those ratings,
# each tool judged by the fold that never saw its family.
#
#   scripts/task_study.sh TASK [OUT_DIR]     (TASK: lifting_pancake or scooping_grains; default OUT_DIR:
#                                             reports/TASK; store: $AFFORDANCE_HOME)
set -euo pipefail
cd "$(dirname "$0")/.."
TASK="${1:?usage: scripts/task_study.sh TASK [OUT_DIR]}"
bash scripts/setup.sh
TOOLWEB="${TOOLWEB:-../shared/data/toolweb}"
OUT="${2:-reports/$TASK}"
N="${N:-4}"
TRIALS="${TRIALS:-5}"
A=.venv/bin/affordance
CSV="$TOOLWEB/$(.venv/bin/python -c 'import sys; from affordance_core.task import get_task
print(get_task(sys.argv[1]).ratings_csv)' "$TASK")"
# the rated tools as evaluate matches them (ToolWeb's CSVs differ in case and list a few files twice)
mapfile -t rated < <(.venv/bin/python -W ignore -c 'import sys; from affordance_core.evaluation import read_labels
print("\n".join(str(t.path) for t in read_labels(sys.argv[1], sys.argv[2])[0]))' "$CSV" "$TOOLWEB")
bases=()
for f in "${rated[@]}"; do bases+=(--base "$f"); done
$A generate --task "$TASK" --method sobol --n "$N" --trials "$TRIALS" --masses "$CSV" "${bases[@]}"
$A dataset info "$TASK"
$A train --dataset "$TASK" --predictor MB+IM --folds 5
$A evaluate --task "$TASK" --tools "$TOOLWEB" --labels "$CSV" --out "$OUT"
