#!/bin/bash
cd /work/exp/wt18
export PYTHONPATH=/work/exp/wt18 OMP_NUM_THREADS=1
/work/main/.venv/bin/python vla_scripts/run_study.py --preset full --out /work/exp/s17/study
