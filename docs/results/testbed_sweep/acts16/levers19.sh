#!/bin/bash
# Sixteenth session: the spaced pair (`--model.num_frames 2 --model.frame_spacing 20`) against frames2 (the contiguous
# pair), on the study's recordings rebuilt with 21 context lines (the only change to the shards: 17 more stored lines
# before each crop's first decision step, which are not decision steps, so the examples are the same). Waits for the
# s9kf2 row (started from the fifteenth session's worktree) to finish first: never two trainings at once.
# usage: bash levers19.sh   (resumable: every step skips what it finds done)
set -u
PY=/work/main/.venv/bin/python; WT=/work/exp/wt_fs; ST=/work/exp/full4/study; L=/work/exp/full4/levers
export PYTHONPATH=$WT OMP_NUM_THREADS=1
for split in "" dev_; do
  [ -f $L/${split}shards_ctx21.done ] || { nice $PY $WT/vla_scripts/build_shards.py --input $ST/data/${split}recordings \
      --output $L/${split}shards_ctx21 --workers 2 --frame_size 224 --frame_layout fovea --fovea_source_width 224 \
      --crop.context_frames 21 --overwrite true > $L/${split}shards_ctx21.log 2>&1 && touch $L/${split}shards_ctx21.done; } \
      || exit 1
done
while pgrep -f "run_lever14.sh" > /dev/null; do sleep 30; done
NAME=fs20 WT=$WT ST=$ST DATA=$L/shards_ctx21 DEV=$L/dev_shards_ctx21 bash /work/main/docs/results/testbed_sweep/acts14/run_lever.sh \
    --model.num_frames 2 --model.frame_spacing 20
