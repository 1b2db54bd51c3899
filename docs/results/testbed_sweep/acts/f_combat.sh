#!/bin/bash
# Exp F: one task, combat:cow, observable expert, intended labels, noise 0.1, paper crops; as A otherwise
WT=/tmp/wt_obs; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/f; mkdir -p $S
T="[combat:cow]"
$PY $WT/vla_scripts/make_demo_data.py --out $S/rec --episodes_per_task 96 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split train --labels intended --view observable > $S/rec.log 2>&1 || exit 1
$PY $WT/vla_scripts/make_demo_data.py --out $S/rec_dev --episodes_per_task 16 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split dev --labels intended --view observable > $S/rec_dev.log 2>&1 || exit 1
$PY $WT/vla_scripts/build_shards.py --input $S/rec --output $S/shards --workers 2 --frame_size 224 --tasks "$T" > $S/shards.log 2>&1 || exit 1
$PY $WT/vla_scripts/build_shards.py --input $S/rec_dev --output $S/dev_shards --workers 2 --frame_size 224 --tasks "$T" --dev_fraction 0 --test_fraction 0 > $S/dev_shards.log 2>&1 || exit 1
$PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards --run_dir $S/train \
    --max_steps 1500 --global_batch_size 16 --per_device_batch_size 8 --save_interval 500 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards --dev_interval 250 --dev_examples 256 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 > $S/train.log 2>&1 || exit 1
$PY $WT/vla_scripts/export.py --checkpoint $S/train/checkpoints/latest --out $S/export > $S/export.log 2>&1 || exit 1
$PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/export]" --names "[combat]" --switching "[fs]" --tasks "$T" \
    --episodes_per_task 32 --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg --greedy true --batch_size 32 --num_threads 2 > $S/srg.log 2>&1
