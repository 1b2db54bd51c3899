#!/bin/bash
# Single-SR of the How-OFF export, sampled (temperature 1, the default) vs greedy actions; 4 tasks x 8 episodes
WT=/tmp/wt_sweep3; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/sweep3
while [ ! -f $S/.done ]; do sleep 20; done
for g in false true; do
  [ -f $S/sr_greedy_$g/results.json ] && continue
  $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/how_off, /work/sweep2/exports/trained_repeat8]" --names "[how_off, how_on_r8]" \
    --switching "[fs]" --tasks "[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]" --episodes_per_task 8 \
    --videos_per_task 0 --bootstrap 1000 --horizon 0 --out $S/sr_greedy_$g --greedy $g --batch_size 32 --num_threads 2 > $S/sr_greedy_$g.log 2>&1 || exit 1
done
touch $S/.sr_done
