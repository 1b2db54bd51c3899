#!/bin/bash
# the DART ablation row: one change (the labels) on the same 96 noise-0.4 episodes; How-OFF, lr 3e-3, 1,000 steps,
# 1 rank, learn_bank_like's dev shards (executed labels, noise 0.1 + 0.4) for both
WT=/tmp/wt_dart; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/dart
B=/work/runs/learn_bank_like
for lab in executed intended; do
  [ -f $S/train_$lab/.done ] && continue
  $PY -m torch.distributed.run --standalone --nproc_per_node=1 --master_port $((29600 + ${#lab})) $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards_$lab --run_dir $S/train_$lab \
    --max_steps 1000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 500 --log_interval 25 \
    --data.num_workers 0 --dev_shards $B/data/dev_shards --dev_interval 200 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --data.window_repeat 8 --optimizer.lr 0.003 > $S/train_$lab.log 2>&1 && touch $S/train_$lab/.done &
done
wait
