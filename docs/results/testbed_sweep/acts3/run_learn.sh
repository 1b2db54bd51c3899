#!/bin/bash
# --preset learn timed alone on the idle box (after rows P, PN and their E1), from the worktree at e8cd37a
source /work/exp/d/train_lib.sh
WT=/tmp/wt_p; export PYTHONPATH=$WT; unset OMP_NUM_THREADS
waitfor "done pn"; waitfor "e1 done"
stamp learn start
cd $WT && $PY vla_scripts/run_study.py --preset learn --out /work/exp/learn7 > $S/learn.log 2>&1
stamp learn done rc=$?
