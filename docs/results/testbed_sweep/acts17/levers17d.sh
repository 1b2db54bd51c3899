#!/bin/bash
# Seventeenth session, last: every BPT readout of fs20 (the study's Table 1 readout rows, the learnable one fit on the
# dev bank only) on this session's banks, then fs40 = fs20 with the pair 40 steps apart (one change against fs20: the
# spacing's dose), on the same recordings rebuilt with 41 context lines (shards_ctx41 / dev_shards_ctx41, built by hand
# while the fresh-clone CI ran: build_shards.py with the preset's flags and --crop.context_frames 41). Waits for the
# shard builds and any test run first.
set -u
PY=/work/main/.venv/bin/python; WT=/work/exp/wt17; ST=/work/exp/s17/study; L=/work/exp/s17/levers
RUN=/work/main/docs/results/testbed_sweep/acts14/run_lever.sh; export PYTHONPATH=$WT OMP_NUM_THREADS=1; cd $WT
while [ ! -f $L/shards_ctx41.done ] || pgrep -f "pytest" > /dev/null; do sleep 20; done
stamp() { echo "$(date -u +%FT%TZ) $*" >> $L/timeline.txt; }
stamp start readouts fs20
[ -f $L/e1r_fs20/results.json ] || $PY $WT/vla_scripts/evaluate.py --mode e1 --dev_bank $ST/banks/dev \
    --test_bank $ST/banks/test --exports "[$L/exports/fs20]" --names "[fs20]" \
    --readouts "[full, before, after, constant, learnable]" --bootstrap 2000 --seed 0 --out $L/e1r_fs20 \
    --num_threads 2 > $L/e1r_fs20.log 2>&1 || exit 1
stamp readouts fs20
NAME=fs40 WT=$WT ST=$ST DATA=$L/shards_ctx41 DEV=$L/dev_shards_ctx41 SR=1 bash $RUN --model.num_frames 2 \
    --model.frame_spacing 40 || exit 1
stamp all done
