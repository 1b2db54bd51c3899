#!/bin/bash
# after the s9k row: a second stacked frame on the study's recipe (study shards, 6,000 steps): one change against
# the study's CaB-When (the tenth session's detection lever, never run on the acting recipe)
export WT=/work/exp/wt_full4 ST=/work/exp/full4/study
while pgrep -f levers15.sh > /dev/null; do sleep 30; done
NAME=frames2 bash /work/exp/full4/run_lever14.sh --model.num_frames 2
