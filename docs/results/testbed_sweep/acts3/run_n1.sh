#!/bin/bash
# Row N1 = e0 with one frame per example (--model.num_frames 1): is the policy copying the motion it sees in its
# four stacked frames (the copycat failure of behaviour cloning) instead of reading the scene?
source /work/exp/d/train_lib.sh
waitfor "evaluated l8 stride 4"
train n1 shards0 --model.num_frames 1 || exit 1
sr n1 4
stamp done n1
