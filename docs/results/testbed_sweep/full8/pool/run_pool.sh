#!/bin/bash
# Lever on the banks' behaviour pool (issue 18: "about half the episodes holding an event"): the study's six exports
# + 6 expert levels (noise 0 .. 0.5), an equal mixture of experts and policies, instead of 9 levels (0 .. 0.4) + 6.
# Same tasks, episodes per task, seeds and horizon as the study's banks; E1 of the six exports, then the controls.
PY=/work/main/.venv/bin/python; export PYTHONPATH=/work/main OMP_NUM_THREADS=1; S=/work/exp/full/study; P=/work/exp/full/pool
T="[craft:crafting_table, craft:stick, combat:cow, combat:chicken, mine:oak_log, mine:iron_ore, smelt:iron_ingot, smelt:cooked_beef]"
E="export:$S/exports"
B="[expert:0, expert:0.1, expert:0.2, expert:0.3, expert:0.4, expert:0.5, $E/binary, $E/hazard, $E/progress, $E/signed_distance, $E/cab_when, $E/cab]"
stamp() { echo "$(date -u +%H:%M:%S) $*" >> $P/timeline.txt; }
stamp start
for split in dev test; do
  [ -f $P/banks/$split/bank.json ] || $PY /work/main/vla_scripts/build_bank.py --out $P/banks/$split --split $split --episodes_per_task 6 --tasks "$T" --behaviour "$B" --workers 2 --seed 0 --horizon 0 > $P/bank_$split.log 2>&1 || exit 1
done
stamp banks
$PY /work/main/vla_scripts/evaluate.py --mode e1 --dev_bank $P/banks/dev --test_bank $P/banks/test --exports "[$S/exports/binary, $S/exports/hazard, $S/exports/progress, $S/exports/signed_distance, $S/exports/cab_when, $S/exports/cab]" --names "[binary, hazard, progress, signed_distance, cab_when, cab]" --readouts "[full, learnable]" --bootstrap 2000 --out $P/e1 --recalibrate true --num_threads 2 > $P/e1.log 2>&1 || exit 1
stamp e1
$PY - <<'PY' > $P/controls.log 2>&1 || exit 1
import json
from pathlib import Path
from prismatic_cab.study.presets import get_preset
from prismatic_cab.study.stages import run_e1_controls
from prismatic_cab.study.versus_controls import versus_controls
P = Path("/work/exp/full/pool")
run_e1_controls("e1_controls", P, get_preset("full"))
rows = versus_controls(P / "e1_controls")
json.dump(rows, open(P / "versus_controls.json", "w"), indent=1)
for k, r in rows.items():
    print(k, r["status"], r["f1"], r["minus_constant"]["f1"], r["minus_constant"]["oneshot_f1"])
PY
stamp controls
