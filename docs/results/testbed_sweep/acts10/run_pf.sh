#!/bin/bash
# Row PF = pn + a factorised button head (--model.button_head factorised): one softmax per key group + an inventory bit
# instead of one softmax over the 4,321 combinations; greedy Single-SR takes its per-key mode. Session 7's data and
# train/sr helpers (/work/exp/d: 4 tasks x 96 observable noise-0.1 episodes, intended labels); worktree at 77d07c8.
source /work/exp/d/train_lib.sh
WT=/tmp/wt_pf; export PYTHONPATH=$WT
stamp start pf at $(git -C $WT rev-parse --short HEAD)
train pf shards0 --data.post_event_actions false --model.num_frames 1 --model.button_head factorised || exit 1
sr pf 4
stamp done pf
