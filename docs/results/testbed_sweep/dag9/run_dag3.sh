#!/bin/bash
# issue 18 lever, third form: the policies' failing rollouts as the detector's negatives, recorded with their OWN
# executed actions (record_dagger --labels executed: the suffix inputs explain the frames, as in a bank) and with no
# action targets on those segments (--data.no_event_actions false: the failure is not imitated); one negative per
# failing rollout under the instruction it was recorded for (--crop.negative_tasks recorded). Otherwise as dag1/dag2:
# the study's 768 expert recordings + 96 rollouts of its six exports (8 tasks x 2 train-split seeds, greedy actions),
# the study's cab_when recipe (frames1, 3000 steps, same seed), scored on the pool banks beside the study's cab_when.
set -e
WT=/tmp/wt_dag3; export PYTHONPATH=$WT OMP_NUM_THREADS=1; PY=/work/main/.venv/bin/python
S=/work/exp/full/study; P=/work/exp/full/pool; D=/work/exp/dag3
T="[craft:crafting_table, craft:stick, combat:cow, combat:chicken, mine:oak_log, mine:iron_ore, smelt:iron_ingot, smelt:cooked_beef]"
stamp() { echo "$(date -u +%F\ %T) $*" >> $D/timeline.txt; }
stamp "start $(cd $WT && git rev-parse --short HEAD)"
roll() {  # export seed
  [ -f $D/rollouts/$1/dagger.json ] || $PY $WT/vla_scripts/record_dagger.py --out $D/rollouts/$1 --export $S/exports/$1 \
    --tasks "$T" --episodes_per_task 2 --seed $2 --greedy_actions true --labels executed > $D/logs/roll_$1.log 2>&1
}
(roll binary 100; roll hazard 101; roll progress 102) & (roll signed_distance 103; roll cab_when 104; roll cab 105) & wait
for m in binary hazard progress signed_distance cab_when cab; do [ -f $D/rollouts/$m/dagger.json ] || { stamp "rollouts $m failed"; exit 1; }; done
stamp rollouts
if [ ! -f $D/shards/manifest.json ]; then
  rm -rf $D/recordings_all; mkdir -p $D/recordings_all
  cp -al $S/data/recordings $D/recordings_all/expert; cp -al $D/rollouts $D/recordings_all/dagger
  $PY $WT/vla_scripts/build_shards.py --input $D/recordings_all --output $D/shards --workers 2 --frame_size 224 \
    --crop.negatives_per_recording 1 --crop.negative_tasks recorded --tasks "$T" > $D/logs/shards.log 2>&1
fi
stamp shards
[ -f $D/exports/cab_when_own_negatives/model.safetensors ] || \
$PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py --config_path $WT/configs/testbed/cab_when.yaml \
  --data_root $D/shards --run_dir $D/train/cab_when --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 \
  --save_interval 1000 --log_interval 100 --data.num_workers 0 --dev_shards $S/data/dev_shards --dev_interval 600 \
  --dev_examples 512 --optimizer.lr 0.003 --model.freeze_vision false --data.post_event_actions false --model.num_frames 1 \
  --data.no_event_actions false > $D/logs/train.log 2>&1
stamp train
[ -d $D/exports/cab_when_own_negatives ] || $PY $WT/vla_scripts/export.py --checkpoint $D/train/cab_when/checkpoints/latest --out $D/exports/cab_when_own_negatives > $D/logs/export.log 2>&1
stamp export
$PY $WT/vla_scripts/evaluate.py --mode e1 --dev_bank $P/banks/dev --test_bank $P/banks/test \
  --exports "[$D/exports/cab_when_own_negatives, $S/exports/cab_when]" --names "[cab_when_own_negatives, cab_when]" \
  --readouts "[full, learnable]" --bootstrap 2000 --out $D/e1 --recalibrate true --num_threads 2 > $D/logs/e1.log 2>&1
stamp e1
$PY $WT/vla_scripts/score_regions.py --scores $D/e1/scores_test.jsonl --bank $P/banks/test > $D/score_regions_test.jsonl
stamp regions
