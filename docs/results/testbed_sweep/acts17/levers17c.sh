#!/bin/bash
# Seventeenth session, continued (replaces levers17b.sh, stopped a minute into its first training once fs20's E1 was
# in: step AUROC 0.835 against frames2's 0.748, so the negatives row is run on the better base): fs20neg8 = fs20 +
# "no event" segments (one change against fs20): 12 noise-0.8 expert recordings per task added to the training
# recordings (86 of 96 without their event: the GUI dwelling and wandering the bank's near-random experts show, which
# the noise-0.1 training recordings never do), each eventless one a whole-recording "no event" segment of the task it
# was recorded for (`--crop.negatives_per_recording 1 --crop.negative_tasks recorded`). Then the Single-SR of the
# three rows. Never two trainings at once. The shards were built by hand while frames2 trained (commands in
# docs/results/testbed_sweep.md).
set -u
WT=/work/exp/wt17; ST=/work/exp/s17/study; L=/work/exp/s17/levers; RUN=/work/main/docs/results/testbed_sweep/acts14/run_lever.sh
while pgrep -f "acts14/run_lever.sh" > /dev/null; do sleep 30; done
NAME=fs20neg8 WT=$WT ST=$ST DATA=$L/shards_neg SR=0 bash $RUN --model.num_frames 2 --model.frame_spacing 20 || exit 1
NAME=fs20 WT=$WT ST=$ST SR=1 bash $RUN --model.num_frames 2 --model.frame_spacing 20 || exit 1
NAME=frames2 WT=$WT ST=$ST SR=1 bash $RUN --model.num_frames 2 || exit 1
NAME=fs20neg8 WT=$WT ST=$ST DATA=$L/shards_neg SR=1 bash $RUN --model.num_frames 2 --model.frame_spacing 20 || exit 1
echo "$(date -u +%FT%TZ) all done" >> $L/timeline.txt
