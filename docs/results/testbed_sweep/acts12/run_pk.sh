#!/bin/bash
# Row PK = PV on combat:cow alone (its 96 recordings; the other tasks' recordings yield no segment): the overfit check
# for steering -- can this backbone turn toward the cow when it is the only task? -- read by the decisive-step probe
# (the deliberate-yaw confusion) and 16 greedy Single-SR episodes. Same flags, seed and 3,000 steps as pv (and pc,
# craft alone). Worktree WT; waits for the row before it (WAIT, a timeline12 line) to finish.
WT=${WT:-/tmp/wt12}; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/d
A=/work/main/docs/results/testbed_sweep
T="[combat:cow]"
FOV="--frame_layout fovea --fovea_source_width 224"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline12.txt; }
while [ -n "$WAIT" ] && ! grep -q "$WAIT" $S/timeline12.txt; do sleep 15; done
stamp start pk at $(git -C $WT rev-parse --short HEAD)
[ -f $S/shards_combat_fov/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_all/seed0 --output $S/shards_combat_fov --workers 2 --frame_size 224 --tasks "$T" $FOV > $S/shards_combat_fov.log 2>&1 || exit 1
[ -f $S/dev_shards_combat_fov/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_dev --output $S/dev_shards_combat_fov --workers 2 --frame_size 224 --tasks "$T" --dev_fraction 0 --test_fraction 0 $FOV > $S/dev_shards_combat_fov.log 2>&1 || exit 1
stamp data pk
[ -f $S/train_pk/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards_combat_fov --run_dir $S/train_pk \
    --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards_combat_fov --dev_interval 500 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 --data.post_event_actions false --model.num_frames 1 \
    > $S/train_pk.log 2>&1 && touch $S/train_pk/.done; } || exit 1
[ -d $S/exports/pk ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_pk/checkpoints/latest --out $S/exports/pk > $S/export_pk.log 2>&1 || exit 1
stamp trained pk
$PY $A/acts12/probe_decisive_steps.py $S/exports/pk combat:cow 4 300 > $S/trace/pk_decisive_combat.json 2> $S/trace/pk_probe.err
[ -f $S/srg_pk_s4/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/pk]" --names "[pk]" \
    --switching "[fs]" --tasks "$T" --episodes_per_task 16 --greedy_actions true --stride 4 \
    --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg_pk_s4 --batch_size 16 --num_threads 2 > $S/srg_pk_s4.log 2>&1 || exit 1
stamp evaluated pk stride 4
