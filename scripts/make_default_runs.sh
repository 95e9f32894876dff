#!/usr/bin/env bash
# Regenerate the shipped default runs in models/ (what `plan` and `demo` use when given no --run): for each
# task, collect its hardest variation with the project's own `collect` (train, a validation split, and the
# holdout), train with the settings below (every one a `train` flag), keep the run folder without the
# dataset. Choices between candidates are made on the validation split only (scripts/choose_on_val.py);
# the holdout is for the figures reported afterwards. About 1.5 hours on the 2-core machine.
#   bash scripts/make_default_runs.sh [DATA_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:-data/defaults}"
py=.venv/bin/python
# box manipulation, mixed top and side views
$py cli.py collect --task box_manipulation --views top,side --pairs 20000 --val 334 --holdout 334 --seed 11 --resume --out "$data/bm_st20k"
$py cli.py train --data "$data/bm_st20k" --model ce-siamese --min-edge-support 2 --force --out "$data/runs/box_manipulation"
# box stacking, the two images of a tuple from different views: the training seed (0 or 1) is chosen on val
$py cli.py collect --task box_stacking --views front,left,right --different-views --pairs 5000 --val 500 --holdout 500 --seed 7 --resume --out "$data/bs_d5k"
for seed in 0 1; do
    $py cli.py train --data "$data/bs_d5k" --model pc-siamese --seed "$seed" --force --out "$data/runs/bs_seed$seed"
done
$py scripts/choose_on_val.py --data "$data/bs_d5k" --runs "$data/runs/bs_seed0" "$data/runs/bs_seed1" --out "$data/runs/box_stacking"
# shelf arrangement, 5 distractors
$py cli.py collect --task shelf_arrangement --views front --distractors 5 --pairs 20000 --val 500 --holdout 500 --seed 7 --resume --out "$data/sa_5d20k"
$py cli.py train --data "$data/sa_5d20k" --model ce-siamese --min-edge-support 2 --force --out "$data/runs/shelf_arrangement"
for task in box_manipulation box_stacking shelf_arrangement; do
    rm -rf "models/$task"
    mkdir -p models
    cp -r "$data/runs/$task" "models/$task"
    rm -f "models/$task/curves.png"
done
du -sh models
