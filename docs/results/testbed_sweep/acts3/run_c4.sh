#!/bin/bash
# Row C4 = e0 + --data.change_repeat 4 (keyframes: button changes and recording starts listed 4 times; commit in WT)
source /work/exp/d/train_lib.sh
WT=/tmp/wt_c; export PYTHONPATH=$WT
waitfor "done n1"
train c4 shards0 --data.change_repeat 4 || exit 1
sr c4 4
stamp done c4
