#!/bin/bash
# issue 18: --preset full from a fixed commit (worktree /tmp/wt_full), stage-resumable
WT=/tmp/wt_full; export PYTHONPATH=$WT OMP_NUM_THREADS=1
cd $WT && echo "$(date -u +%F\ %T) start $(git rev-parse --short HEAD)" >> /work/exp/full/timeline.txt
/work/main/.venv/bin/python $WT/vla_scripts/run_study.py --preset full --out /work/exp/full/study > /work/exp/full/study.log 2>&1
echo "$(date -u +%F\ %T) end rc=$?" >> /work/exp/full/timeline.txt
