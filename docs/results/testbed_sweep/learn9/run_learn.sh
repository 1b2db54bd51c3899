#!/bin/bash
# issue 18: --preset learn re-timed with the full preset's recipe (observable expert, post-event action targets
# masked, loader_workers 0), alone on the 2-core box, from a fixed commit
WT=/tmp/wt_learn9; export PYTHONPATH=$WT OMP_NUM_THREADS=1
cd $WT && echo "$(date -u +%F\ %T) start $(git rev-parse --short HEAD)" >> /work/exp/learn9/timeline.txt
/usr/bin/time -v /work/main/.venv/bin/python $WT/vla_scripts/run_study.py --preset learn --out /work/exp/learn9/study > /work/exp/learn9/study.log 2> /work/exp/learn9/time.log
echo "$(date -u +%F\ %T) end rc=$?" >> /work/exp/learn9/timeline.txt
