#!/bin/bash
# Seventeenth session: the sixteenth session's folders were lost with its machine, so the spaced pair is measured
# against the contiguous pair on data rebuilt here: the full preset's data stage (same tasks, seeds, 96 noise-0.1
# expert episodes per task, dev recordings) with 21 context lines per crop (room for a pair 20 steps apart; the
# decision steps are the same), and banks of six noised experts only (the six exports that fill the study's banks
# were lost too). The preset's expert pool (noise 0 .. 0.5) succeeds in 46 of 48 dev episodes, so the pool here
# reaches into near-random behaviour for the no-event half (eval_experts.py, 6 seeds x 8 tasks: noise 0.7 succeeds
# in 33%, 0.9 in 2%): noise 0, 0.2, 0.4, 0.7, 0.8, 0.9, about half the episodes with an event. Rows: frames2 (--model.num_frames 2) and fs20 (the same + --model.frame_spacing 20),
# one change between them; E1 of both first, then their Single-SR. Never two trainings at once.
# usage: bash levers17.sh   (resumable: every step skips what it finds done)
set -u
PY=/work/main/.venv/bin/python; WT=/work/exp/wt17; ST=/work/exp/s17/study; L=/work/exp/s17/levers
RUN=/work/main/docs/results/testbed_sweep/acts14/run_lever.sh
export PYTHONPATH=$WT OMP_NUM_THREADS=1; mkdir -p $ST $L; cd $WT   # python -c puts the cwd first on sys.path
stamp() { echo "$(date -u +%FT%TZ) $*" >> $L/timeline.txt; }
stamp data start at $(git -C $WT rev-parse --short HEAD)
$PY -c "
from dataclasses import replace; from pathlib import Path
from prismatic_cab.study.presets import get_preset; from prismatic_cab.study.stages import stage_data
p = get_preset('full'); p = replace(p, shards_extra=(*p.shards_extra, '--crop.context_frames', '21'))
print(stage_data(Path('$ST'), p)[1])" > $L/data.log 2>&1 || exit 1
stamp data done
for split in dev test; do
  [ -f $ST/banks/$split/bank.json ] || [ -f $ST/banks/$split.done ] || { nice $PY $WT/vla_scripts/build_bank.py \
      --out $ST/banks/$split --split $split --episodes_per_task 6 --tasks "[craft:crafting_table, craft:stick, \
combat:cow, combat:chicken, mine:oak_log, mine:iron_ore, smelt:iron_ingot, smelt:cooked_beef]" \
      --behaviour "[expert:0, expert:0.2, expert:0.4, expert:0.7, expert:0.8, expert:0.9]" --workers 2 --seed 0 \
      --horizon 0 > $L/bank_$split.log 2>&1 && touch $ST/banks/$split.done; } || exit 1
done
stamp banks done
while pgrep -f "acts14/run_lever.sh" > /dev/null; do sleep 30; done   # a row started earlier finishes first
for sr in 0 1; do
  NAME=frames2 WT=$WT ST=$ST SR=$sr bash $RUN --model.num_frames 2 || exit 1
  NAME=fs20 WT=$WT ST=$ST SR=$sr bash $RUN --model.num_frames 2 --model.frame_spacing 20 || exit 1
done
stamp all done
