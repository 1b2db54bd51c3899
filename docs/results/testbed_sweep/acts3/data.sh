#!/bin/bash
# Session 7 data: e0's recordings (seed 0) + dev, and data seed 1 (row K's second half); shards of each.
WT=/tmp/wt_d; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/d
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline.txt; }
stamp start
[ -f $S/rec_all/seed0/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_all/seed0 --episodes_per_task 96 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split train --labels intended --view observable > $S/rec0.log 2>&1 || exit 1
[ -f $S/rec_dev/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_dev --episodes_per_task 16 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split dev --labels intended --view observable > $S/rec_dev.log 2>&1 || exit 1
[ -f $S/shards0/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_all/seed0 --output $S/shards0 --workers 2 --frame_size 224 --tasks "$T" > $S/shards0.log 2>&1 || exit 1
[ -f $S/dev_shards/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_dev --output $S/dev_shards --workers 2 --frame_size 224 --tasks "$T" --dev_fraction 0 --test_fraction 0 > $S/dev_shards.log 2>&1 || exit 1
stamp data0
[ -f $S/rec_all/seed1/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_all/seed1 --episodes_per_task 96 --seed 1 --tasks "$T" --workers 2 --noise 0.1 --split train --labels intended --view observable > $S/rec1.log 2>&1 || exit 1
[ -f $S/shards01/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_all --output $S/shards01 --workers 2 --frame_size 224 --tasks "$T" > $S/shards01.log 2>&1 || exit 1
stamp data01
