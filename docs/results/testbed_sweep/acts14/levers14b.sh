#!/bin/bash
# after frames2: post60 at 1.5x steps (its action-target examples per run back to the study's count)
export WT=/work/exp/wt_full4 ST=/work/exp/full4/study L=/work/exp/full4/levers
while ! grep -q "single_sr frames2" $L/timeline.txt; do sleep 30; done
NAME=post60s9k DATA=$L/shards_post60 bash /work/exp/full4/run_lever14.sh --max_steps 9000
