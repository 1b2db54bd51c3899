#!/bin/bash
# reordered: post60 at 1.5x steps first (the action examples' count back to the study's), then a second frame
export WT=/work/exp/wt_full4 ST=/work/exp/full4/study L=/work/exp/full4/levers
NAME=post60s9k DATA=$L/shards_post60 bash /work/exp/full4/run_lever14.sh --max_steps 9000
NAME=frames2 bash /work/exp/full4/run_lever14.sh --model.num_frames 2
