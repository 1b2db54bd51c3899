#!/bin/bash
# Row PC = PV on craft:crafting_table alone (its 96 recordings, 92 with the event; the other tasks' recordings yield
# no segment): the same 3000 steps of 16 now see each craft decision step ~4x as often. The overfit check for
# acting -- can this backbone learn the click on the slot at all? -- read by the expert-state probe and 16 greedy
# Single-SR episodes. Same flags and seed as pv; worktree at 5abaa8a.
WT=/tmp/wt_fov; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/d
T="[craft:crafting_table]"
FOV="--frame_layout fovea --fovea_source_width 224"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline_pv.txt; }
while ! grep -q "evaluated pd" $S/timeline_pv.txt; do sleep 15; done
stamp start pc at $(git -C $WT rev-parse --short HEAD)
[ -f $S/shards_craft_fov/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_all/seed0 --output $S/shards_craft_fov --workers 2 --frame_size 224 --tasks "$T" $FOV > $S/shards_craft_fov.log 2>&1 || exit 1
[ -f $S/dev_shards_craft_fov/manifest.json ] || $PY $WT/vla_scripts/build_shards.py --input $S/rec_dev --output $S/dev_shards_craft_fov --workers 2 --frame_size 224 --tasks "$T" --dev_fraction 0 --test_fraction 0 $FOV > $S/dev_shards_craft_fov.log 2>&1 || exit 1
stamp data pc
[ -f $S/train_pc/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards_craft_fov --run_dir $S/train_pc \
    --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards_craft_fov --dev_interval 500 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 --data.post_event_actions false --model.num_frames 1 \
    > $S/train_pc.log 2>&1 && touch $S/train_pc/.done; } || exit 1
[ -d $S/exports/pc ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_pc/checkpoints/latest --out $S/exports/pc > $S/export_pc.log 2>&1 || exit 1
stamp trained pc
$PY /work/main/docs/results/testbed_sweep/acts11/probe_expert_states.py $S/exports/pc craft:crafting_table 4 40 > $S/trace/pc_probe_expert_states.json 2> $S/trace/pc_probe.err
[ -f $S/srg_pc_s4/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/pc]" --names "[pc]" \
    --switching "[fs]" --tasks "$T" --episodes_per_task 16 --greedy_actions true --stride 4 \
    --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg_pc_s4 --batch_size 16 --num_threads 2 > $S/srg_pc_s4.log 2>&1 || exit 1
stamp evaluated pc stride 4
