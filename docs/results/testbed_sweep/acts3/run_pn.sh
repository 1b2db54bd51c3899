#!/bin/bash
# Row PN = p0 + one frame (--data.post_event_actions false --model.num_frames 1): the two changes that each improved
# the held-out detector curves, together
source /work/exp/d/train_lib.sh
WT=/tmp/wt_p; export PYTHONPATH=$WT
train pn shards0 --data.post_event_actions false --model.num_frames 1 || exit 1
sr pn 4
stamp done pn
