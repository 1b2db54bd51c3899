#!/bin/bash
# issue 18 lever: DAgger round 1 on learn_bank_like's data, one change against sweep3/how_off
WT=/tmp/wt_dagger; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT
B=/work/runs/learn_bank_like; D=/work/dagger1; S=/work/sweep3
T='[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]'
set -e
$PY $WT/vla_scripts/record_dagger.py --out $D/rollouts --export $S/exports/how_off --tasks "$T" \
   --episodes_per_task 16 --seed 100 --expert_share 0.5 --batch_size 16 > $D/record.log 2>&1
if [ ! -d $D/recs ]; then
  mkdir -p $D/recs.tmp && cp -al $B/data/recordings/testbed $D/recs.tmp/testbed && cp -al $B/data/recordings/noise0.4 $D/recs.tmp/noise0.4 \
   && mkdir $D/recs.tmp/dagger && cp -al $D/rollouts/*.mp4 $D/rollouts/*.jsonl $D/recs.tmp/dagger/ && mv $D/recs.tmp $D/recs
fi
[ -f $D/shards/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $D/recs --output $D/shards --frame_size 224 \
   --dev_fraction 0 --test_fraction 0 --workers 2 --crop.pre_event 600 --crop.post_buffer 600 \
   --crop.negatives_per_recording 4 --tasks "$T" > $D/shards.log 2>&1
if [ ! -f $D/train/.done ]; then
  $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $D/shards --run_dir $D/train \
    --max_steps 1000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 500 --log_interval 50 \
    --data.num_workers 1 --dev_shards $B/data/dev_shards --dev_interval 200 --dev_examples 1024 --overwrite true \
    --model.freeze_vision false --data.window_repeat 8 > $D/train.log 2>&1
  $PY $WT/vla_scripts/export.py --checkpoint $D/train/checkpoints/latest --out $D/export >> $D/train.log 2>&1
  touch $D/train/.done
fi
[ -f $D/e1/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e1 --dev_bank $B/banks/dev --test_bank $B/banks/test \
    --exports "[$D/export]" --names "[dagger1]" --readouts "[full]" \
    --bootstrap 1000 --out $D/e1 --recalibrate true --num_threads 1 > $D/e1.log 2>&1
[ -f $D/sr/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$D/export]" --names "[dagger1]" \
    --switching "[fs]" --tasks "$T" --episodes_per_task 8 --videos_per_task 0 --bootstrap 1000 --horizon 0 \
    --out $D/sr --batch_size 32 --num_threads 1 > $D/sr.log 2>&1
touch $D/.done
