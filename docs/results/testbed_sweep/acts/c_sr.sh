#!/bin/bash
# greedy Single-SR (How-OFF: BPT tokens unused by the actions, so --greedy true = greedy actions), 4 tasks x 16
WT=/tmp/wt; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/exp/c; NAME=$1
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
[ -f $S/srg_$NAME/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/$NAME]" --names "[$NAME]" \
      --switching "[fs]" --tasks "$T" --episodes_per_task 16 \
      --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg_$NAME --greedy true --batch_size 32 --num_threads 2 > $S/srg_$NAME.log 2>&1
