#!/bin/bash
# Stop s9kf2 once its step-2000 checkpoint is written (it resumes from there), so the spaced-pair row fs20
# (levers19.sh, waiting for it) runs first; then resume s9kf2 after fs20 finishes.
L=/work/exp/full4/levers
until [ -f $L/train_s9kf2/checkpoints/step-002000/COMPLETE ] && grep -q step-002000 $L/train_s9kf2/checkpoints/latest; do sleep 10; done
sleep 20
pkill -f "run_lever14.sh"; pkill -f "train_s9kf2"; sleep 5
echo "$(date -u +%FT%TZ) s9kf2 stopped after its step-2000 checkpoint (fs20 first; resumes after it)" >> $L/timeline.txt
while pgrep -f "levers19.sh" > /dev/null; do sleep 30; done
NAME=s9kf2 WT=/work/exp/wt_full4 ST=/work/exp/full4/study bash /work/exp/full4/run_lever14.sh --max_steps 9000 --model.num_frames 2
