#!/bin/bash
# Issue 18's full study from a fixed commit (a git worktree beside the repo): resumes from its done markers.
# usage: nohup bash /work/exp/full4/run.sh &
C=3a1c708; WT=/work/exp/wt_full4; D=/work/exp/full4
[ -d $WT ] || git -C /work/main worktree add --detach $WT $C || exit 1
echo "$(date -u +%FT%TZ) start at $(git -C $WT rev-parse --short HEAD)" >> $D/timeline.txt
cd $WT && PYTHONPATH=$WT OMP_NUM_THREADS=1 /work/main/.venv/bin/python vla_scripts/run_study.py --preset full \
    --out $D/study >> $D/study.log 2>&1
echo "$(date -u +%FT%TZ) exit $?" >> $D/timeline.txt
