#!/bin/bash
# the How-ON exposure-bias lever: cab with scheduled sampling 0.5, else the study's cab training; E1 on the study's banks
set -e
cd /work/exp/wt18
export PYTHONPATH=/work/exp/wt18 OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
S=/work/exp/s17/study; O=/work/exp/s18
date -u +%H:%M:%S >> $O/timeline.txt
$PY -m torch.distributed.run --standalone --nproc_per_node=2 vla_scripts/train.py --config_path configs/testbed/cab.yaml --data_root $S/data/shards --run_dir $O/cab_ss --max_steps 6000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 200 --data.num_workers 0 --dev_shards $S/data/dev_shards --dev_interval 1200 --dev_examples 512 --optimizer.lr 0.003 --model.freeze_vision false --data.post_event_actions false --model.num_frames 1 --data.task_balance true --model.backbone.type paligemma-tiny-wide --model.num_frames 2 --model.frame_spacing 20 --model.completion.scheduled_sampling 0.5 --resume true > $O/train2.log 2>&1
date -u +%H:%M:%S >> $O/timeline.txt
$PY vla_scripts/export.py --checkpoint $O/cab_ss/checkpoints/latest --out $O/export_cab_ss > $O/export.log 2>&1
$PY vla_scripts/evaluate.py --mode e1 --dev_bank $S/banks/dev --test_bank $S/banks/test --exports "[$O/export_cab_ss]" --names "[cab_ss]" --readouts "[full]" --bootstrap 2000 --out $O/e1_cab_ss --num_threads 2 > $O/e1.log 2>&1
date -u +%H:%M:%S >> $O/timeline.txt
