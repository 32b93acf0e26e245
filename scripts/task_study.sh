#!/usr/bin/env bash
# A task's ToolWeb study (reports/TASK), as scripts/toolweb_study.sh is hammering's:
# - the task's dataset of every ToolWeb tool people rated for it, with its measured mass (itself and $N Sobol
#   variants, $TRIALS trials each: 4 and 5 unless set; $METHOD: sobol over every tool's bounds unless set, or
#   local, around each tool), and our MB+IM trained on it with 5 family folds;
# - where the task has a canonical built-in (lifting: the spatula; scooping: the ladle), the thesis' three trained on
#   sweeps of it and of the pencil (dataset TASK_thesis, $STEPS steps each way per entry, 18 unless set, $TRIALS
#   trials each): SO, SP+I and SP-I (LO, LP+I, LP-I);
# - the evaluation of them, the simulator ($EVAL_TRIALS trials, 10 unless set) and the baselines against those
#   ratings, each tool judged by the MB+IM fold that never saw its family.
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
EVAL_TRIALS="${EVAL_TRIALS:-10}"
METHOD="${METHOD:-sobol}"
STEPS="${STEPS:-18}"
A=.venv/bin/affordance
PY=".venv/bin/python -W ignore -c"
CSV="$TOOLWEB/$($PY 'import sys; from affordance_core.task import task_spec
print(task_spec(sys.argv[1]).ratings_csv)' "$TASK")"
# the rated tools as evaluate matches them (ToolWeb's CSVs differ in case and list a few files twice)
mapfile -t rated < <($PY 'import sys; from affordance_core.evaluation import read_labels
print("\n".join(str(t.path) for t in read_labels(sys.argv[1], sys.argv[2])[0]))' "$CSV" "$TOOLWEB")
bases=()
for f in "${rated[@]}"; do bases+=(--base "$f"); done
$A generate --task "$TASK" --method "$METHOD" --n "$N" --trials "$TRIALS" --masses "$CSV" "${bases[@]}"
$A dataset info "$TASK"
$A train --dataset "$TASK" --predictor MB+IM --folds 5
# the thesis-style three, where the task has a canonical tool: their names (SO SP+I SP-I; LO LP+I LP-I) and that tool
read -r -a thesis < <($PY 'import sys; from affordance_core.learning import task_specs
print(" ".join(n for n, s in task_specs(sys.argv[1]).items() if s.bases))' "$TASK")
predictors=()
if [ "${#thesis[@]}" -gt 0 ]; then
  canonical=$($PY 'import sys; from affordance_core.learning import CANONICAL_TOOLS
print(CANONICAL_TOOLS[sys.argv[1]][0])' "$TASK")
  $A generate --task "$TASK" --dataset "${TASK}_thesis" --method sweep --steps "$STEPS" --trials "$TRIALS" \
    --base "$canonical" --base pencil
  for p in "${thesis[@]}"; do predictors+=(--predictor "$p"); done
  $A train --dataset "${TASK}_thesis" "${predictors[@]}"
fi
$A evaluate --task "$TASK" --tools "$TOOLWEB" --labels "$CSV" --out "$OUT" --trials "$EVAL_TRIALS" "${predictors[@]}" \
  --predictor MB+IM
