#!/bin/bash
# after frames2: every BPT readout of the best lever row (post60s9k) on the study's E1 banks (the study's Table 1
# readout rows: full, before, after, constant, learnable), as the study's e1 stage scores cab_when
export PYTHONPATH=/work/exp/wt_full4 OMP_NUM_THREADS=1; ST=/work/exp/full4/study; L=/work/exp/full4/levers
while pgrep -f levers16.sh > /dev/null; do sleep 30; done
echo "$(date -u +%FT%TZ) start readouts post60s9k" >> $L/timeline.txt
[ -f $L/e1r_post60s9k/results.json ] || /work/main/.venv/bin/python /work/exp/wt_full4/vla_scripts/evaluate.py --mode e1 \
    --dev_bank $ST/banks/dev --test_bank $ST/banks/test --exports "[$L/exports/post60s9k]" --names "[post60s9k]" \
    --readouts "[full, before, after, constant, learnable]" --bootstrap 2000 --seed 0 --out $L/e1r_post60s9k \
    --num_threads 2 > $L/e1r_post60s9k.log 2>&1
echo "$(date -u +%FT%TZ) readouts post60s9k" >> $L/timeline.txt
