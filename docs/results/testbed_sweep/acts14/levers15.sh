#!/bin/bash
# the study's recipe at 9,000 steps on its own shards (separates post60s9k's two changes); resumable across sessions
export WT=/work/exp/wt_full4 ST=/work/exp/full4/study
NAME=s9k bash /work/exp/full4/run_lever14.sh --max_steps 9000
