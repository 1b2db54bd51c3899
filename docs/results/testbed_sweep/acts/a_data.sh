#!/bin/bash
# Exp A: can BC act at all? one task (mine:oak_log), noise 0.1 with intended labels, paper crops.
WT=/tmp/wt; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/exp/a
T="[mine:oak_log]"
$PY $WT/vla_scripts/make_demo_data.py --out $S/rec --episodes_per_task 96 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split train --labels intended > $S/rec.log 2>&1 || exit 1
$PY $WT/vla_scripts/make_demo_data.py --out $S/rec_dev --episodes_per_task 16 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split dev --labels intended > $S/rec_dev.log 2>&1 || exit 1
$PY $WT/vla_scripts/build_shards.py --input $S/rec --output $S/shards --workers 2 --frame_size 224 --tasks "$T" > $S/shards.log 2>&1 || exit 1
$PY $WT/vla_scripts/build_shards.py --input $S/rec_dev --output $S/dev_shards --workers 2 --frame_size 224 --tasks "$T" --dev_fraction 0 --test_fraction 0 > $S/dev_shards.log 2>&1 || exit 1
touch $S/.data_done
