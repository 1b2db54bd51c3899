#!/bin/bash
# issue 18 levers, one change at a time against sweep2/trained_repeat8 (tiny, vision trained, window_repeat 8, How-ON)
WT=/tmp/wt_sweep3; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT
B=/work/runs/learn_bank_like; S=/work/sweep3
train() { # name config extra...
  name=$1; cfg=$2; shift 2
  [ -f $S/$name/.done ] && return 0
  $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/$cfg.yaml --data_root $B/data/shards --run_dir $S/$name \
    --max_steps 1000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 500 --log_interval 50 \
    --data.num_workers 1 --dev_shards $B/data/dev_shards --dev_interval 200 --dev_examples 1024 --overwrite true \
    --model.freeze_vision false --data.window_repeat 8 "$@" > $S/$name.log 2>&1 || exit 1
  $PY $WT/vla_scripts/export.py --checkpoint $S/$name/checkpoints/latest --out $S/exports/$name >> $S/$name.log 2>&1 || exit 1
  touch $S/$name/.done
}
train how_off cab_when
train sched05 cab --model.completion.scheduled_sampling 0.5
for pos in false true; do
  [ -f $S/e1_pos_$pos/results.json ] && continue
  $PY $WT/vla_scripts/evaluate.py --mode e1 --dev_bank $B/banks/dev --test_bank $B/banks/test \
    --exports "[$S/exports/how_off, $S/exports/sched05]" --names "[how_off, sched05]" --readouts "[full]" \
    --bootstrap 1000 --out $S/e1_pos_$pos --recalibrate true --num_threads 1 --first_position $pos > $S/e1_pos_$pos.log 2>&1 || exit 1
done
touch $S/.done
