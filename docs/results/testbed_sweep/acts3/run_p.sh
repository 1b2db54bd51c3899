#!/bin/bash
# Row P = e0 + --data.post_event_actions false (no action targets after t*: craft's after-completion walking in the
# world view, under the same instruction, outnumbers its t = 0 inventory press 30:1)
source /work/exp/d/train_lib.sh
WT=/tmp/wt_p; export PYTHONPATH=$WT
waitfor "done c4"
train p0 shards0 --data.post_event_actions false || exit 1
sr p0 4
stamp done p0
