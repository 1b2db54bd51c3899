#!/bin/bash
# Exp C training: How-OFF, tiny, vision trained, lr 3e-3, 2 ranks; export; Single-SR 4 tasks x 16
WT=/tmp/wt; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/c
NAME=$1; SH=$2; STEPS=$3; shift 3; EXTRA="$@"
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
[ -f $S/train_$NAME/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/$SH --run_dir $S/train_$NAME \
    --max_steps $STEPS --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards --dev_interval 500 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 $EXTRA > $S/train_$NAME.log 2>&1 && touch $S/train_$NAME/.done; } || exit 1
[ -d $S/exports/$NAME ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_$NAME/checkpoints/latest --out $S/exports/$NAME > $S/export_$NAME.log 2>&1 || exit 1
[ -f $S/sr_$NAME/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/$NAME]" --names "[$NAME]" \
      --switching "[fs]" --tasks "$T" --episodes_per_task 16 \
      --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/sr_$NAME --greedy false --batch_size 32 --num_threads 2 > $S/sr_$NAME.log 2>&1
