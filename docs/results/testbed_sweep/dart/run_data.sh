#!/bin/bash
# issue 18 lever (data only this session): the same 4 tasks x 24 noise-0.4 full-horizon episodes recorded twice,
# lines = executed actions vs the expert's intended ones (--labels intended); same seeds -> same episodes and frames.
# Shards with learn_bank_like's flags. Training + Single-SR are the next session's (one change: the labels).
WT=/tmp/wt_dart; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/dart
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
for lab in executed intended; do
  [ -f $S/rec_$lab/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_$lab --episodes_per_task 24 \
     --seed 5 --tasks "$T" --workers 1 --noise 0.4 --split train --full_horizon true --labels $lab > $S/rec_$lab.log 2>&1 || exit 1
  [ -f $S/shards_$lab/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_$lab --output $S/shards_$lab \
     --workers 1 --frame_size 224 --crop.pre_event 600 --crop.post_buffer 600 --crop.negatives_per_recording 4 \
     --tasks "$T" > $S/shards_$lab.log 2>&1 || exit 1
done
touch $S/.data_done
