#!/usr/bin/env bash
# The paper's table for every dataset family at the paper's budget: 2250 training and 250 validation tuples
# (2500 together; the holdout apart, as the paper's), seed 21, every model at the defaults of this commit
# (chosen on the BS_f and BM_st val splits: docs/results.md).  Each table goes to OUT/FAMILY.md (+ .csv,
# _tsne.png) as it lands; a stopped run resumes (collect --resume, family_table reuses finished runs).
#   bash benchmarks/budget_tables.sh [DATA_DIR] [OUT_DIR] [FAMILY ...]
# FAMILY: bm_t bm_s bm_st bs_f bs_d sa_0d sa_5d (default: all).  About 15 min a family on one core.
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:-data/budget}"; out="${2:-benchmarks/results/budget}"; shift 2 || true
families=("$@"); [ ${#families[@]} -gt 0 ] || families=(bm_t bm_s bm_st bs_f bs_d sa_0d sa_5d)
py=.venv/bin/python
models="${MODELS:-raw,pca,pc-siamese,ce-siamese}"
mkdir -p "$out" "$data/tables"
for family in "${families[@]}"; do
    spec=($($py benchmarks/families.py "$family"))
    $py cli.py collect "${spec[@]}" --pairs 2250 --val 250 --seed 21 --resume --workers 2 --out "$data/$family" >/dev/null
    $py benchmarks/family_table.py --data "$data/$family" --out "$data/tables/$family" --models "$models" \
        > "$data/tables/$family.log" 2>&1 || { echo "$family failed: $data/tables/$family.log" >&2; exit 1; }
    cp "$data/tables/$family/table.md" "$out/$family.md"
    cp "$data/tables/$family/table.csv" "$out/$family.csv"
    cp "$data/tables/$family/tsne.png" "$out/${family}_tsne.png"
    echo "$family: $out/$family.md"
done
