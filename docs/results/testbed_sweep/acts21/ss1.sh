#!/bin/bash
# Lever (after the s21 study): cab with scheduled sampling 1.0 against the study's cab (0.5). The study's own training
# command for cab (study.stages._train_cmd at 2c4288e: same data, steps, seed, winning select setting) with that one
# flag changed; exported; scored on the study's dev/test banks; pooled with the study's cab/full and cab_when/full
# rows and evaluated together (paired differences). Resumable (the training resumes from its last checkpoint).
set -euo pipefail
S=${S:-/work/exp/s21/study}; O=${O:-/work/exp/s21/ss1}; W=${W:-/work/exp/wt19}
HERE=$(cd "$(dirname "$0")" && pwd)
PY=/work/main/.venv/bin/python
export PYTHONPATH=$W OMP_NUM_THREADS=1
mkdir -p "$O"; cd "$W"
echo "start $(date -u +%FT%TZ)" >> "$O/timeline.txt"
mapfile -t CMD < <($PY - "$S" "$O" <<'PYEOF'
import sys
from pathlib import Path
from prismatic_cab.study.presets import get_preset
from prismatic_cab.study.stages import _train_cmd, chosen_setting
study, out = Path(sys.argv[1]), Path(sys.argv[2])
preset = get_preset("full")
cmd = _train_cmd(preset, "cab", out / "cab_ss1", study / "data" / "shards", chosen_setting(study, preset)[1])
at = cmd.index("--model.completion.scheduled_sampling")
assert cmd[at + 1] == "0.5", cmd[at + 1]
cmd[at + 1] = "1.0"
print("\n".join(cmd))
PYEOF
)
[ -f "$O/cab_ss1/.done" ] || { "${CMD[@]}" > "$O/train.log" 2>&1 && touch "$O/cab_ss1/.done"; }
echo "trained $(date -u +%FT%TZ)" >> "$O/timeline.txt"
[ -f "$O/export/model.safetensors" ] || $PY vla_scripts/export.py --checkpoint "$O/cab_ss1/checkpoints/latest" --out "$O/export" > "$O/export.log" 2>&1
[ -f "$O/e1/results.json" ] || $PY vla_scripts/evaluate.py --mode e1 --dev_bank "$S/banks/dev" --test_bank "$S/banks/test" --exports "[$O/export]" --names "[cab_ss1]" --readouts "[full]" --bootstrap 2000 --out "$O/e1" --num_threads 2 > "$O/e1.log" 2>&1
$PY "$HERE/pool_rows.py" "$O/paired" "$O/e1:cab_ss1/full" "$S/e1:cab/full" "$S/e1:cab_when/full"
$PY vla_scripts/evaluate.py --mode e1 --dev_scores "$O/paired/scores_dev.jsonl" --test_scores "$O/paired/scores_test.jsonl" --calibrate_by f1 --bootstrap 2000 --seed 0 --out "$O/paired/e1" > "$O/paired.log" 2>&1
echo "end $(date -u +%FT%TZ)" >> "$O/timeline.txt"
