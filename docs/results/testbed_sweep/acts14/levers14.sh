#!/bin/bash
# after sig1 (its own chain): the post-event crops lever, then a second frame (each step resumable by its markers)
export WT=/work/exp/wt_full4 ST=/work/exp/full4/study L=/work/exp/full4/levers
while ! grep -q "single_sr sig1" $L/timeline.txt; do sleep 30; done
while [ ! -f $L/shards_post60.done ]; do sleep 30; done
NAME=post60 DATA=$L/shards_post60 bash /work/exp/full4/run_lever14.sh
NAME=frames2 bash /work/exp/full4/run_lever14.sh --model.num_frames 2
