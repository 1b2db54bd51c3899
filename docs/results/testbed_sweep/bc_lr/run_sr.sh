#!/bin/bash
# Single-SR of the lr 0.003 / 1,000-step How-OFF export (its action head below the task lookup), sampled; same
# 4 tasks x 8 episodes as how_off/run_sr.sh (whose how_off export: 1/32 sampled, 0/32 greedy)
WT=/tmp/wt_lr; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/lr
[ -d $S/exports/lr0.003_1k ] || $PY $WT/vla_scripts/export.py --checkpoint $S/lr0.003_1k/checkpoints/latest --out $S/exports/lr0.003_1k > $S/export.log 2>&1 || exit 1
[ -f $S/sr/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/lr0.003_1k]" --names "[lr0.003_1k]" \
    --switching "[fs]" --tasks "[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]" --episodes_per_task 8 \
    --videos_per_task 0 --bootstrap 1000 --horizon 0 --out $S/sr --greedy false --batch_size 32 --num_threads 1 > $S/sr.log 2>&1 || exit 1
touch $S/.sr_done
