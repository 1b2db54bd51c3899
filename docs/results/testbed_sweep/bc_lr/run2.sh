#!/bin/bash
# second round: one change at a time against lr 0.003 (300 steps): window_repeat 1; then lr 0.003 for 1000 steps
WT=/tmp/wt_lr; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1
B=/work/runs/learn_bank_like; S=/work/lr
run() { name=$1; steps=$2; shift 2
  [ -f $S/$name/.done ] && return 0
  $PY -m torch.distributed.run --standalone --nproc_per_node=1 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $B/data/shards --run_dir $S/$name \
    --max_steps $steps --global_batch_size 16 --per_device_batch_size 8 --save_interval 0 --log_interval 25 \
    --data.num_workers 0 --dev_shards $B/data/dev_shards --dev_interval 100 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 "$@" > $S/$name.log 2>&1 || exit 1
  touch $S/$name/.done; }
run lr0.003_repeat1 300 --data.window_repeat 1
run lr0.003_1k 1000 --data.window_repeat 8
