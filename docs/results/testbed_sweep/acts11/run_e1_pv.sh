#!/bin/bash
# E1 of pn (same-code rescoring) and pv on the sixth session's bank J (4 tasks x 8 episodes per split; behaviours
# expert:0.1 / expert:0.4 / the e0 and h0 policies), dev-calibrated, scored together so the paired CIs are of one run.
WT=/tmp/wt_fov; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/d; J=/work/exp/j
$PY $WT/vla_scripts/evaluate.py --mode e1 --dev_bank $J/banks/dev --test_bank $J/banks/test \
    --exports "[$S/exports/pn, $S/exports/pv]" --names "[pn, pv]" \
    --readouts "[full]" --bootstrap 1000 --out $S/e1_pv --recalibrate true --num_threads 2 > $S/e1_pv.log 2>&1
