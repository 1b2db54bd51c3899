#!/bin/bash
# e0 reproduced (greedy Single-SR at the deployed stride 4), row L = e0 + --data.rare_button_repeat 8 (commit bfe285b),
# then e0 queried every step (stride 1: each chunk's first action only)
source /work/exp/d/train_lib.sh
waitfor data0
train e0 shards0 || exit 1
sr e0 4
WT=/tmp/wt_r; export PYTHONPATH=$WT
train l8 shards0 --data.rare_button_repeat 8 || exit 1
sr l8 4
sr e0 1
stamp done main
