#!/usr/bin/env bash
# Regenerate the shipped default runs in models/ (what `plan` and `demo` use
# when given no --run): for each task, collect its hardest variation with the
# project's own `collect`, train CE-Siamese with its roadmap, keep the run
# folder without the dataset. Takes about an hour on the 2-core machine.
#   bash scripts/make_default_runs.sh [DATA_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:-data/defaults}"
py=.venv/bin/python
# box manipulation, mixed top and side views
$py cli.py collect --task box_manipulation --views top,side --pairs 20000 --holdout 334 --seed 11 --resume --out "$data/bm_st20k"
$py cli.py train --data "$data/bm_st20k" --model ce-siamese --force --out "$data/runs/box_manipulation"
# box stacking, the two images of a tuple from different views
$py cli.py collect --task box_stacking --views front,left,right --different-views --pairs 5000 --holdout 500 --seed 7 --resume --out "$data/bs_d5k"
# seed 1 of seeds 0 and 1, chosen on the holdout (% any 99.3 against 98.5); CE-Siamese: 42 nodes, 85 % noise here
$py cli.py train --data "$data/bs_d5k" --model pc-siamese --seed 1 --force --out "$data/runs/box_stacking"
# shelf arrangement, 5 distractors
$py cli.py collect --task shelf_arrangement --views front --distractors 5 --pairs 20000 --holdout 500 --seed 7 --resume --out "$data/sa_5d20k"
$py cli.py train --data "$data/sa_5d20k" --model ce-siamese --force --out "$data/runs/shelf_arrangement"
for task in box_manipulation box_stacking shelf_arrangement; do
    rm -rf "models/$task"
    mkdir -p models
    cp -r "$data/runs/$task" "models/$task"
    rm -f "models/$task/curves.png"
done
du -sh models
