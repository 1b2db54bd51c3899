#!/bin/bash
# Exp C: 4 tasks x 96 noise-0.1 episodes, intended labels, paper crops (+ dev 16/task)
WT=/tmp/wt; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/exp/c; mkdir -p $S
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
LAB=${1:-intended}
[ -f $S/rec_$LAB/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_$LAB --episodes_per_task 96 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split train --labels $LAB > $S/rec_$LAB.log 2>&1 || exit 1
[ -f $S/rec_dev/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_dev --episodes_per_task 16 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split dev --labels intended > $S/rec_dev.log 2>&1 || exit 1
[ -f $S/shards_$LAB/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_$LAB --output $S/shards_$LAB --workers 2 --frame_size 224 --tasks "$T" > $S/shards_$LAB.log 2>&1 || exit 1
[ -f $S/dev_shards/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_dev --output $S/dev_shards --workers 2 --frame_size 224 --tasks "$T" --dev_fraction 0 --test_fraction 0 > $S/dev_shards.log 2>&1 || exit 1
