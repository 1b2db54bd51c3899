#!/bin/bash
# Exp A training: How-OFF, tiny, vision trained, lr 3e-3, 2 ranks; then export + Single-SR on the one task.
WT=/tmp/wt; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/a
NAME=${1:-howoff}; STEPS=${2:-1500}; shift 2; EXTRA="$@"
[ -f $S/train_$NAME/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards --run_dir $S/train_$NAME \
    --max_steps $STEPS --global_batch_size 16 --per_device_batch_size 8 --save_interval 500 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards --dev_interval 250 --dev_examples 256 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 $EXTRA > $S/train_$NAME.log 2>&1 && touch $S/train_$NAME/.done; } || exit 1
[ -d $S/exports/$NAME ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_$NAME/checkpoints/latest --out $S/exports/$NAME > $S/export_$NAME.log 2>&1 || exit 1
$PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/$NAME]" --names "[$NAME]" \
      --switching "[fs]" --tasks "[mine:oak_log]" --episodes_per_task 32 \
      --videos_per_task 2 --bootstrap 1000 --horizon 0 --out $S/sr_$NAME --greedy false --batch_size 32 --num_threads 2 > $S/sr_$NAME.log 2>&1
