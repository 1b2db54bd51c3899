#!/bin/bash
# the steps lever on the best row so far (How-OFF, vision trained, window_repeat 8): 3000 steps instead of 1000
WT=/tmp/wt_sweep3; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT
B=/work/runs/learn_bank_like; S=/work/sweep3
while [ ! -f $S/.sr_done ]; do sleep 20; done
name=how_off_3k
if [ ! -f $S/$name/.done ]; then
  $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $B/data/shards --run_dir $S/$name \
    --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 500 --log_interval 50 \
    --data.num_workers 1 --dev_shards $B/data/dev_shards --dev_interval 500 --dev_examples 1024 --overwrite true \
    --model.freeze_vision false --data.window_repeat 8 > $S/$name.log 2>&1 || exit 1
  $PY $WT/vla_scripts/export.py --checkpoint $S/$name/checkpoints/latest --out $S/exports/$name >> $S/$name.log 2>&1 || exit 1
  touch $S/$name/.done
fi
$PY $WT/vla_scripts/evaluate.py --mode e1 --dev_bank $B/banks/dev --test_bank $B/banks/test \
    --exports "[$S/exports/how_off_3k]" --names "[how_off_3k]" --readouts "[full]" \
    --bootstrap 1000 --out $S/e1_how_off_3k --recalibrate true --num_threads 1 > $S/e1_how_off_3k.log 2>&1 || exit 1
touch $S/.long_done
