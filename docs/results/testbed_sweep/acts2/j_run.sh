#!/bin/bash
# Exp J: E1 of e0 (observable expert data), g1 (+ DAgger round 1), h0 (steady camera labels) on one pair of banks
# (4 tasks x 8 episodes per split at T_max, behaviours expert:0.1, expert:0.4, the e0 and h0 policies).
WT=/tmp/wt_g; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/j
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
B="[expert:0.1, expert:0.4, export:/work/exp/g/exports/e0, export:/work/exp/h/exports/h0]"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline.txt; }
stamp start
for split in dev test; do
  $PY $WT/vla_scripts/build_bank.py --out $S/banks/$split --split $split --episodes_per_task 8 --tasks "$T" \
      --behaviour "$B" --workers 2 --seed 0 --batch_size 8 > $S/bank_$split.log 2>&1 || exit 1
done
stamp banks
$PY $WT/vla_scripts/evaluate.py --mode e1 --dev_bank $S/banks/dev --test_bank $S/banks/test \
    --exports "[/work/exp/g/exports/e0, /work/exp/g/exports/g1, /work/exp/h/exports/h0]" --names "[e0, g1, h0]" \
    --readouts "[full]" --bootstrap 1000 --out $S/e1 --recalibrate true --num_threads 2 > $S/e1.log 2>&1 || exit 1
stamp done
