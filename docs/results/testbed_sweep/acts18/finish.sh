#!/bin/bash
# after the study: the report again from main (paired claims), published into docs/results/testbed.md
set -e
cd /work/main
test -f /work/exp/s17/study/report/.done
mv /work/exp/s17/study/report/.done /work/exp/s17/study/report/.done.wt18
cp /work/exp/s17/study/report.md /work/exp/s17/study/report_wt18.md
OMP_NUM_THREADS=1 .venv/bin/python vla_scripts/run_study.py --preset full --out /work/exp/s17/study --publish docs/results/testbed.md
