#!/bin/bash
# One acting row of the twelfth session: train NAME for STEPS on SHARDS (session 7's recordings in /work/exp/d) with
# DEV dev shards, the eleventh session's recipe (one frame, post-event action targets masked, lr 3e-3, vision trained)
# plus the row's own flags ("$@"), then export, the craft expert-state probe, the decisive-step probes of the four
# tasks, and 16 greedy E2 test episodes per task at stride 4. Worktree WT (a fixed commit).
# usage: NAME=pw6 STEPS=6000 SHARDS=shards0_fov DEV=dev_shards_fov WT=/tmp/wt12 bash run_row.sh [train flags...]
PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/d
A=/work/main/docs/results/testbed_sweep
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline12.txt; }
stamp start $NAME at $(git -C $WT rev-parse --short HEAD), $STEPS steps, $SHARDS, flags: "$@"
[ -f $S/train_$NAME/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/$SHARDS --run_dir $S/train_$NAME \
    --max_steps $STEPS --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/$DEV --dev_interval 500 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 --data.post_event_actions false --model.num_frames 1 \
    "$@" > $S/train_$NAME.log 2>&1 && touch $S/train_$NAME/.done; } || exit 1
[ -d $S/exports/$NAME ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_$NAME/checkpoints/latest --out $S/exports/$NAME > $S/export_$NAME.log 2>&1 || exit 1
stamp trained $NAME
$PY $A/acts11/probe_expert_states.py $S/exports/$NAME craft:crafting_table 4 40 > $S/trace/${NAME}_probe_expert_states.json 2> $S/trace/${NAME}_probe.err
for task in craft:crafting_table combat:cow mine:oak_log smelt:cooked_beef; do
  $PY $A/acts12/probe_decisive_steps.py $S/exports/$NAME $task 4 300 > $S/trace/${NAME}_decisive_${task%%:*}.json 2>> $S/trace/${NAME}_probe.err
done
[ -f $S/srg_${NAME}_s4/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/$NAME]" --names "[$NAME]" \
    --switching "[fs]" --tasks "$T" --episodes_per_task 16 --greedy_actions true --stride 4 \
    --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg_${NAME}_s4 --batch_size 32 --num_threads 2 > $S/srg_${NAME}_s4.log 2>&1 || exit 1
stamp evaluated $NAME stride 4
