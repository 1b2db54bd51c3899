# shared by the session-7 run scripts: train NAME SHARDS [extra train flags...], then export; sr NAME STRIDE
WT=${WT:-/tmp/wt_d}; PY=/work/main/.venv/bin/python; export PYTHONPATH=$WT OMP_NUM_THREADS=1; S=/work/exp/d
T="[craft:crafting_table, combat:cow, mine:oak_log, smelt:cooked_beef]"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $S/timeline.txt; }
train() { NAME=$1; SH=$2; shift 2
  [ -f $S/train_$NAME/.done ] || { $PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
    --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/$SH --run_dir $S/train_$NAME \
    --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 1000 --log_interval 25 \
    --data.num_workers 0 --dev_shards $S/dev_shards --dev_interval 500 --dev_examples 512 --overwrite true \
    --model.freeze_vision false --optimizer.lr 0.003 "$@" > $S/train_$NAME.log 2>&1 && touch $S/train_$NAME/.done; } || return 1
  [ -d $S/exports/$NAME ] || $PY $WT/vla_scripts/export.py --checkpoint $S/train_$NAME/checkpoints/latest --out $S/exports/$NAME > $S/export_$NAME.log 2>&1 || return 1
  stamp trained $NAME
}
sr() { NAME=$1; STRIDE=$2
  [ -f $S/srg_${NAME}_s$STRIDE/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e2 --exports "[$S/exports/$NAME]" --names "[$NAME]" \
      --switching "[fs]" --tasks "$T" --episodes_per_task 16 --greedy_actions true --stride $STRIDE \
      --videos_per_task 1 --bootstrap 1000 --horizon 0 --out $S/srg_${NAME}_s$STRIDE --batch_size 32 --num_threads 2 > $S/srg_${NAME}_s$STRIDE.log 2>&1
  stamp evaluated $NAME stride $STRIDE
}
waitfor() { while ! grep -q "$1" $S/timeline.txt 2>/dev/null; do sleep 10; done; }
