#!/bin/bash
# Exp E: as C (4 tasks x 96 noise-0.1, intended labels, paper crops) with the observable expert (--view observable)
WT=/tmp/wt_obs; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/exp/c
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
[ -f $S/rec_obs/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_obs --episodes_per_task 96 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split train --labels intended --view observable > $S/rec_obs.log 2>&1 || exit 1
[ -f $S/rec_dev_obs/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_dev_obs --episodes_per_task 16 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split dev --labels intended --view observable > $S/rec_dev_obs.log 2>&1 || exit 1
[ -f $S/shards_obs/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_obs --output $S/shards_obs --workers 2 --frame_size 224 --tasks "$T" > $S/shards_obs.log 2>&1 || exit 1
[ -f $S/dev_shards_obs/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_dev_obs --output $S/dev_shards_obs --workers 2 --frame_size 224 --tasks "$T" --dev_fraction 0 --test_fraction 0 > $S/dev_shards_obs.log 2>&1 || exit 1
