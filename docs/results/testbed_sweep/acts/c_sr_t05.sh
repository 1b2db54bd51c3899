#!/bin/bash
# EXPERIMENT ONLY (uncommitted patch in /tmp/wt_hack: predict's default temperature 0.5): every token sampled at T=0.5
WT=/tmp/wt_hack; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/exp/c; NAME=$1
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
[ -f $S/srt_$NAME/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/$NAME]" --names "[$NAME]" \
      --switching "[fs]" --tasks "$T" --episodes_per_task 16 \
      --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srt_$NAME --batch_size 32 --num_threads 1 > $S/srt_$NAME.log 2>&1
