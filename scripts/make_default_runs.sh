#!/usr/bin/env bash
# Regenerate the shipped default runs in models/ (what `plan` and `demo` use when given no --run): for each
# task, collect its hardest variation at the paper's budget with the project's own `collect` (2250 training
# and 250 validation tuples: 2500 together; the holdout apart, as the paper's), train PC-Siamese and
# CE-Siamese at the defaults of core/defaults.py, and ship the one that plans better on the validation split
# (scripts/choose_on_val.py; the holdout is for the figures reported afterwards).  About 40 min on the
# 2-core machine.
#   bash scripts/make_default_runs.sh [DATA_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:-data/defaults}"
py=.venv/bin/python
for pair in "box_manipulation bm_st" "box_stacking bs_d" "shelf_arrangement sa_5d"; do
    set -- $pair
    task=$1 family=$2
    $py cli.py collect $($py benchmarks/families.py "$family") --pairs 2250 --val 250 --seed 21 --resume \
        --out "$data/$family"
    for model in pc-siamese ce-siamese; do
        $py cli.py train --data "$data/$family" --model "$model" --force --out "$data/runs/${task}_$model"
    done
    $py scripts/choose_on_val.py --data "$data/$family" --runs "$data/runs/${task}_pc-siamese" \
        "$data/runs/${task}_ce-siamese" --out "$data/runs/$task"
done
for task in box_manipulation box_stacking shelf_arrangement; do
    rm -rf "models/$task"
    mkdir -p models
    cp -r "$data/runs/$task" "models/$task"
    rm -f "models/$task/curves.png"
    $py -c "import sys; from learning.run import write_manifest; write_manifest(sys.argv[1])" "models/$task"  # signed without it
done
du -sh models
