#!/bin/bash
# E1 of pn (after n1 and p0) on the sixth session's bank J (4 tasks x 8 episodes per split; behaviours expert:0.1 / expert:0.4 /
# the e0 and h0 policies), dev-calibrated; e0's and K's scores on the same bank come from acts2/k_e1 (merged after)
source /work/exp/d/train_lib.sh
WT=/tmp/wt_p; export PYTHONPATH=$WT
J=/work/exp/j
stamp e1 pn start
$PY $WT/vla_scripts/evaluate.py --mode e1 --dev_bank $J/banks/dev --test_bank $J/banks/test \
    --exports "[$S/exports/pn]" --names "[pn]" \
    --readouts "[full]" --bootstrap 1000 --out $S/e1_pn --recalibrate true --num_threads 2 > $S/e1_pn.log 2>&1 || exit 1
stamp e1 pn done
