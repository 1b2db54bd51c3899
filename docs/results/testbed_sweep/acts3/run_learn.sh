#!/bin/bash
# --preset learn timed alone on the idle box (after row C4), from the worktree at e8cd37a
source /work/exp/d/train_lib.sh
WT=/tmp/wt_p; export PYTHONPATH=$WT; unset OMP_NUM_THREADS
waitfor "done p0"
stamp learn start
cd $WT && $PY vla_scripts/run_study.py --preset learn --out /work/exp/learn > $S/learn.log 2>&1
stamp learn done rc=$?
