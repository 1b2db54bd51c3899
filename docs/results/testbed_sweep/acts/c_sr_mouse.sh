#!/bin/bash
# EXPERIMENT ONLY (uncommitted hack in /tmp/wt_hack): buttons sampled, mouse greedy (--greedy_actions true there)
WT=/tmp/wt_hack; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/exp/c; NAME=$1
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
[ -f $S/srm_$NAME/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/$NAME]" --names "[$NAME]" \
      --switching "[fs]" --tasks "$T" --episodes_per_task 16 \
      --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srm_$NAME --greedy_actions true --batch_size 32 --num_threads 1 > $S/srm_$NAME.log 2>&1
