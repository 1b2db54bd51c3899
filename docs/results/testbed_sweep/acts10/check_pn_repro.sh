#!/bin/bash
# Row PN's training at PF's commit (77d07c8): the same flags as run_pn.sh (joint button head), stopped after the first
# logged steps; its losses equal session 7's train_pn/metrics.jsonl bit for bit (pn_reproduced_first_steps.jsonl), so
# PN is a same-code baseline for PF (one change: --model.button_head factorised).
source /work/exp/d/train_lib.sh
WT=/tmp/wt_pf; export PYTHONPATH=$WT
$PY -m torch.distributed.run --standalone --nproc_per_node=2 $WT/vla_scripts/train.py \
  --config_path $WT/configs/testbed/cab_when.yaml --data_root $S/shards0 --run_dir /tmp/pnr50 \
  --max_steps 3000 --global_batch_size 16 --per_device_batch_size 8 --save_interval 0 --log_interval 25 \
  --data.num_workers 0 --overwrite true --model.freeze_vision false --optimizer.lr 0.003 \
  --data.post_event_actions false --model.num_frames 1 &
while [ "$(grep -c '"loss"' /tmp/pnr50/metrics.jsonl 2>/dev/null)" -lt 3 ]; do sleep 5; done; kill %1
python3 - "$S/train_pn/metrics.jsonl" <<'PY'
import json, sys
keep = lambda path: [{k: v for k, v in json.loads(l).items() if k.startswith(("loss", "bpt_", "grad_norm", "lr"))}
                     for l in open(path) if '"loss"' in l][:3]
print("identical losses" if keep("/tmp/pnr50/metrics.jsonl") == keep(sys.argv[1]) else "DIFFERENT")
PY
