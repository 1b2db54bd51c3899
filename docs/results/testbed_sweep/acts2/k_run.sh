#!/bin/bash
# Exp K: e0 with twice the data (the same 96 observable-expert episodes per task + 96 more from data seed 1),
# intended labels, the same 3000 steps: is acting data-bound?
WT=/tmp/wt_g; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/k; G=/work/exp/g
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline.txt; }
stamp start
mkdir -p $S/rec_all; [ -d $S/rec_all/seed0 ] || cp -al $G/rec_all/expert $S/rec_all/seed0   # hard links: rglob does not follow a symlink (as run: the symlink replaced by hand before the shards)
[ -f $S/rec_all/seed1/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_all/seed1 --episodes_per_task 96 --seed 1 --tasks "$T" --workers 2 --noise 0.1 --split train --labels intended --view observable > $S/rec.log 2>&1 || exit 1
stamp recorded
while [ ! -f /work/exp/j/timeline.txt ] || ! grep -q done /work/exp/j/timeline.txt; do sleep 10; done   # J first
[ -f $S/shards/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_all --output $S/shards --workers 2 --frame_size 224 --tasks "$T" > $S/shards.log 2>&1 || exit 1
ln -sfn $G/dev_shards $S/dev_shards
stamp data
[ -f $S/train/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards --run_dir $S/train \
    --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards --dev_interval 500 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 > $S/train.log 2>&1 && touch $S/train/.done; } || exit 1
[ -d $S/export ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train/checkpoints/latest --out $S/export > $S/export.log 2>&1 || exit 1
stamp trained
$PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/export]" --names "[k0]" --switching "[fs]" --tasks "$T" \
    --episodes_per_task 16 --greedy_actions true --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg \
    --batch_size 32 --num_threads 2 > $S/srg.log 2>&1
stamp done
