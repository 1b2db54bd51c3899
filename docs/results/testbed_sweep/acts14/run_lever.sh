#!/bin/bash
# One lever row against the full study's own CaB-When: the same shards, dev shards, steps, seed and flags as the
# study's cab_when training (the select stage's winning setting) plus the row's flags ("$@"); then its export scored on
# the study's own E1 banks (dev calibration, test report: the study's always-fire) and its greedy Single-SR over the
# study's 8 tasks x 12 E2 test seeds (as the study's e2_single). Worktree WT (a fixed commit), study folder ST.
# DATA / DEV (optional): other shard folders of the same recordings (a data lever); default the study's own
# SR=0 (optional): stop after E1 (a second call with SR=1 skips what is done and runs the Single-SR)
# usage: NAME=sig1 WT=/work/exp/wt_full4 ST=/work/exp/full4/study bash run_lever.sh --model.camera_target_sigma 1.0
PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; L=$(dirname $ST)/levers; mkdir -p $L
T="[craft:crafting_table, craft:stick, combat:cow, combat:chicken, mine:oak_log, mine:iron_ore, smelt:iron_ingot, smelt:cooked_beef]"
# a training cut off (a session's end) resumes from its latest checkpoint; a fresh one overwrites a partial folder
resume_or_overwrite() { [ -f $L/train_$NAME/checkpoints/latest ] && echo --resume true || echo --overwrite true; }
stamp() { echo "$(date -u +%FT%TZ) $*" >> $L/timeline.txt; }
stamp start $NAME at $(git -C $WT rev-parse --short HEAD), flags: "$@"
[ -f $L/train_$NAME/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root ${DATA:-$ST/data/shards} --run_dir $L/train_$NAME \
    --max_steps 6000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 200 \
    --data.num_workers 0 --dev_shards ${DEV:-$ST/data/dev_shards} --dev_interval 1200 --dev_examples 512 --optimizer.lr 0.003 \
    --model.freeze_vision false --data.post_event_actions false --model.num_frames 1 --data.task_balance true \
    --model.backbone.type paligemma-tiny-wide $(resume_or_overwrite) "$@" > $L/train_$NAME.log 2>&1 \
    && touch $L/train_$NAME/.done; } || exit 1
[ -d $L/exports/$NAME ] || $PY $WT/vla_scripts/export.py --checkpoint $L/train_$NAME/checkpoints/latest \
    --out $L/exports/$NAME > $L/export_$NAME.log 2>&1 || exit 1
stamp trained $NAME
[ -f $L/e1_$NAME/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e1 --dev_bank $ST/banks/dev \
    --test_bank $ST/banks/test --exports "[$L/exports/$NAME]" --names "[$NAME]" --bootstrap 2000 --seed 0 \
    --out $L/e1_$NAME --num_threads 2 > $L/e1_$NAME.log 2>&1 || exit 1
stamp e1 $NAME
[ "${SR:-1}" = 0 ] && exit 0
[ -f $L/sr_$NAME/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$L/exports/$NAME]" \
    --names "[$NAME]" --switching "[fs]" --tasks "$T" --episodes_per_task 12 --greedy_actions true \
    --videos_per_task 0 --bootstrap 2000 --horizon 0 --out $L/sr_$NAME --num_threads 2 > $L/sr_$NAME.log 2>&1 || exit 1
stamp single_sr $NAME
