#!/bin/bash
# Exp I: F (combat:cow x 96 observable, intended labels, 1500 steps) with the paligemma-testbed backbone (112 px,
# patch 14, 4-layer 96-wide vision tower, 128-wide decoder): is combat's failure to turn a perception limit?
WT=/tmp/wt_g; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/i; G=/work/exp/g
T="[combat:cow]"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline.txt; }
stamp start
[ -f $S/shards/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $G/rec_all/expert --output $S/shards --workers 2 --frame_size 112 --tasks "$T" > $S/shards.log 2>&1 || exit 1
[ -f $S/dev_shards/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $G/rec_dev --output $S/dev_shards --workers 2 --frame_size 112 --tasks "$T" --dev_fraction 0 --test_fraction 0 > $S/dev_shards.log 2>&1 || exit 1
stamp data
[ -f $S/train/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards --run_dir $S/train \
    --max_steps 1500 --global_batch_size 16 --per_device_batch_size 8 --save_interval 500 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards --dev_interval 250 --dev_examples 256 --overwrite true \
    --model.backbone.type paligemma-testbed --model.freeze_vision false --optimizer.lr 0.003 > $S/train.log 2>&1 && touch $S/train/.done; } || exit 1
[ -d $S/export ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train/checkpoints/latest --out $S/export > $S/export.log 2>&1 || exit 1
stamp trained
$PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/export]" --names "[combat_testbed]" --switching "[fs]" --tasks "$T" \
    --episodes_per_task 32 --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg --greedy_actions true --batch_size 32 --num_threads 2 > $S/srg.log 2>&1
stamp done
