#!/bin/bash
# issue 18, BC lever: learning rate, one change at a time against how_off (cab_when, vision trained, window_repeat 8)
# short (300 steps) and small (1 rank, 1 thread) beside the full study; dev controls logged (b13e8d4)
WT=/tmp/wt_lr; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1
B=/work/runs/learn_bank_like; S=/work/lr
for lr in 0.0003 0.001 0.003; do
  name=lr$lr
  [ -f $S/$name/.done ] && continue
  $PY -m torch.distributed.run --standalone --nproc_per_node=1 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $B/data/shards --run_dir $S/$name \
    --max_steps 300 --global_batch_size 16 --per_device_batch_size 8 --save_interval 0 --log_interval 25 \
    --data.num_workers 0 --dev_shards $B/data/dev_shards --dev_interval 100 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --data.window_repeat 8 --optimizer.lr $lr > $S/$name.log 2>&1 || exit 1
  touch $S/$name/.done
done
