#!/bin/bash
# Row PD = PV + one policy-side DAgger round: 96 rollouts of the pv export (4 tasks x 24 train-split seeds from 100,
# greedy actions, beta = expert_share 0.5, lines = the noiseless observable expert's labels), aggregated with pv's 384
# expert recordings; a rollout without the event gives one whole-recording segment under its own instruction
# (--crop.negatives_per_recording 1 --crop.negative_tasks recorded) whose action targets are trained (no_event_actions
# stays true): the expert's answer in the failing states the policy reaches (the cursor past the slot, pinned in a
# corner). Retrained from scratch with pv's flags and seed; same dev shards; worktree at 5abaa8a.
WT=/tmp/wt_fov; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/d
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
FOV="--frame_layout fovea --fovea_source_width 224"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline_pv.txt; }
stamp start pd at $(git -C $WT rev-parse --short HEAD)
[ -f $S/rec_pd_dagger/dagger.json ] || $PY $WT/vla_scripts/record_dagger.py --out $S/rec_pd_dagger --export $S/exports/pv \
    --tasks "$T" --episodes_per_task 24 --seed 100 --expert_share 0.5 --greedy_actions true --view observable \
    --batch_size 32 > $S/rec_pd_dagger.log 2>&1 || exit 1
stamp dagger pd
if [ ! -f $S/shards_pd_fov/manifest.json ]; then
  rm -rf $S/rec_pd; mkdir -p $S/rec_pd; cp -al $S/rec_all/seed0 $S/rec_pd/expert; cp -al $S/rec_pd_dagger $S/rec_pd/dagger
  $PY $WT/vla_scripts/build_shards.py --input $S/rec_pd --output $S/shards_pd_fov --workers 2 --frame_size 224 --tasks "$T" $FOV \
    --crop.negatives_per_recording 1 --crop.negative_tasks recorded > $S/shards_pd_fov.log 2>&1 || exit 1
fi
stamp data pd
[ -f $S/train_pd/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards_pd_fov --run_dir $S/train_pd \
    --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards_fov --dev_interval 500 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 --data.post_event_actions false --model.num_frames 1 \
    > $S/train_pd.log 2>&1 && touch $S/train_pd/.done; } || exit 1
[ -d $S/exports/pd ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_pd/checkpoints/latest --out $S/exports/pd > $S/export_pd.log 2>&1 || exit 1
stamp trained pd
[ -f $S/srg_pd_s4/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/pd]" --names "[pd]" \
    --switching "[fs]" --tasks "$T" --episodes_per_task 16 --greedy_actions true --stride 4 \
    --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg_pd_s4 --batch_size 32 --num_threads 2 > $S/srg_pd_s4.log 2>&1 || exit 1
stamp evaluated pd stride 4
