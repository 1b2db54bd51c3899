#!/bin/bash
# Exp G: E (4 tasks x 96 observable, intended labels, 3000 steps) then one DAgger round (beta 0.5, greedy policy
# actions, noiseless observable expert labels, 4 x 24 episodes) aggregated with the expert data, retrained from scratch.
WT=/tmp/wt_g; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/g
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline.txt; }
stamp start
[ -f $S/rec_all/expert/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_all/expert --episodes_per_task 96 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split train --labels intended --view observable > $S/rec.log 2>&1 || exit 1
[ -f $S/rec_dev/ground_truth.json ] || $PY $WT/vla_scripts/make_demo_data.py --out $S/rec_dev --episodes_per_task 16 --seed 0 --tasks "$T" --workers 2 --noise 0.1 --split dev --labels intended --view observable > $S/rec_dev.log 2>&1 || exit 1
[ -f $S/shards0/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_all/expert --output $S/shards0 --workers 2 --frame_size 224 --tasks "$T" > $S/shards0.log 2>&1 || exit 1
[ -f $S/dev_shards/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_dev --output $S/dev_shards --workers 2 --frame_size 224 --tasks "$T" --dev_fraction 0 --test_fraction 0 > $S/dev_shards.log 2>&1 || exit 1
stamp data
train() { NAME=$1; SH=$2
  [ -f $S/train_$NAME/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/$SH --run_dir $S/train_$NAME \
    --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards --dev_interval 500 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 > $S/train_$NAME.log 2>&1 && touch $S/train_$NAME/.done; } || exit 1
  [ -d $S/exports/$NAME ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_$NAME/checkpoints/latest --out $S/exports/$NAME > $S/export_$NAME.log 2>&1 || exit 1
  stamp trained $NAME
  [ -f $S/srg_$NAME/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/$NAME]" --names "[$NAME]" \
      --switching "[fs]" --tasks "$T" --episodes_per_task 16 --greedy_actions true \
      --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg_$NAME --batch_size 32 --num_threads 2 > $S/srg_$NAME.log 2>&1
  stamp evaluated $NAME
}
train e0 shards0
[ -f $S/rec_all/dagger1/dagger.json ] || $PY $WT/vla_scripts/record_dagger.py --out $S/rec_all/dagger1 --export $S/exports/e0 --tasks "$T" --episodes_per_task 24 --seed 100 --expert_share 0.5 --greedy_actions true --view observable --batch_size 32 > $S/dagger1.log 2>&1 || exit 1
stamp dagger1
[ -f $S/shards1/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_all --output $S/shards1 --workers 2 --frame_size 224 --tasks "$T" > $S/shards1.log 2>&1 || exit 1
train g1 shards1
stamp done
