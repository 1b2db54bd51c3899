#!/bin/bash
# Row PV = pn + the fovea frame layout (build_shards --frame_layout fovea --fovea_source_width 224): the top half of
# each 224 px frame is the whole view (224 x 112), the bottom half the 224 x 112 source pixels around the crosshair
# (or the GUI cursor) one for one. Same recordings as pn (session 7's /work/exp/d: 4 tasks x 96 observable noise-0.1
# episodes, intended labels; dev = 16 dev-split episodes per task), same training flags and seed; worktree at 5abaa8a.
WT=/tmp/wt_fov; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/d
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
FOV="--frame_layout fovea --fovea_source_width 224"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline_pv.txt; }
stamp start pv at $(git -C $WT rev-parse --short HEAD)
[ -f $S/shards0_fov/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_all/seed0 --output $S/shards0_fov --workers 2 --frame_size 224 --tasks "$T" $FOV > $S/shards0_fov.log 2>&1 || exit 1
[ -f $S/dev_shards_fov/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_dev --output $S/dev_shards_fov --workers 2 --frame_size 224 --tasks "$T" --dev_fraction 0 --test_fraction 0 $FOV > $S/dev_shards_fov.log 2>&1 || exit 1
stamp data pv
# wait for the fresh-clone suite, so the training has the box (never two heavy jobs at once)
while [ ! -f /work/exp/ci13.done ]; do sleep 15; done
[ -f $S/train_pv/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards0_fov --run_dir $S/train_pv \
    --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards_fov --dev_interval 500 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 --data.post_event_actions false --model.num_frames 1 \
    > $S/train_pv.log 2>&1 && touch $S/train_pv/.done; } || exit 1
[ -d $S/exports/pv ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_pv/checkpoints/latest --out $S/exports/pv > $S/export_pv.log 2>&1 || exit 1
stamp trained pv
[ -f $S/srg_pv_s4/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/pv]" --names "[pv]" \
    --switching "[fs]" --tasks "$T" --episodes_per_task 16 --greedy_actions true --stride 4 \
    --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg_pv_s4 --batch_size 32 --num_threads 2 > $S/srg_pv_s4.log 2>&1 || exit 1
stamp evaluated pv stride 4
