#!/bin/bash
# Single-SR of both DART-row exports (sampled; the same 4 tasks x 8 episodes as bc_lr/run_sr.sh), side by side
WT=/tmp/wt_dart; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT; S=/work/dart
while [ ! -f $S/train_executed/.done ] || [ ! -f $S/train_intended/.done ]; do sleep 10; done
for lab in executed intended; do
  ( [ -d $S/exports/$lab ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_$lab/checkpoints/latest --out $S/exports/$lab > $S/export_$lab.log 2>&1
    [ -f $S/sr_$lab/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/$lab]" --names "[$lab]" \
      --switching "[fs]" --tasks "[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]" --episodes_per_task 8 \
      --videos_per_task 0 --bootstrap 1000 --horizon 0 --out $S/sr_$lab --greedy false --batch_size 32 --num_threads 1 > $S/sr_$lab.log 2>&1 ) &
done
wait
touch $S/.sr_done
