"""The paper's ablations (ii) BPT window radius K and (iii) train-time timestamp jitter, plus the scheduled-sampling
row, on the study's own data and banks (the ``ablations`` preset; issue 11).

Why these stages reuse the main run: every row is the ``cab`` method (When+How) trained with the selected
setting and one override, on the same shards, steps and seed; the main ``cab`` export is the K=20, a=0 row.
E1 scores each new export on the same dev/test banks (one process per row, two at a time), then one E1 over
the merged score files (the main row's from ``e1/``) gives every row's F1 / False Completion with paired
95% CIs; jittered rows are evaluated with the clean t*. E2 runs each row under CD on the study's
composites with the rule calibrated on the dev bank for that row (the main row's E2 is ``e2/``'s cab CD).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from prismatic_cab.eval.core.results import MethodId
from prismatic_cab.eval.core.scores_io import read_scores, write_scores
from prismatic_cab.study.presets import StudyPreset
from prismatic_cab.study.runner import PY, SCRIPTS, THREADS, listing, run_commands
from prismatic_cab.study.stages import chosen_setting, e2_command, train_all

ABLATED = "cab"        # the method every ablation row retrains
MAIN_ROW = "main"      # the main run's cab export: K = 20, a = 0, and the preset's own cab overrides


def _dir(out: Path) -> Path:
    return out / "ablations"


def stage_ablation_train(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    _, chosen = chosen_setting(out, p)
    trained = train_all("ablation_train", out, p, [(row, ABLATED, _dir(out) / "train" / row, (*chosen, *args))
                                                   for row, args in p.ablations])
    return trained["commands"], trained["runs"]


def stage_ablation_exports(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    cmds = [(row, [PY, str(SCRIPTS / "export.py"), "--checkpoint",
                   str(_dir(out) / "train" / row / "checkpoints" / "latest"),
                   "--out", str(_dir(out) / "exports" / row)])
            for row, _ in p.ablations if not (_dir(out) / "exports" / row / "model.safetensors").exists()]
    run_commands("ablation_exports", out, cmds, p.parallel)
    return [c for _, c in cmds], {"rows": [row for row, _ in p.ablations]}


def _merge_scores(parts: list[tuple[str, Path, str]], dst: Path) -> int:
    """Records of ``(row, score file, method)`` renamed to ``<row>/full`` into one score file."""
    merged = [replace(r, method=str(MethodId(row, "full"))) for row, path, method in parts
              for r in read_scores(path) if r.method == method]
    write_scores(dst, merged)
    return len(merged)


def stage_ablation_e1(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    root = _dir(out)
    rows = [row for row, _ in p.ablations]
    parts = [(row, [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e1", "--dev_bank", str(out / "banks" / "dev"),
                    "--test_bank", str(out / "banks" / "test"), "--exports", listing([str(root / "exports" / row)]),
                    "--names", listing([row]), "--readouts", "[full]", "--bootstrap", "1",
                    "--out", str(root / "e1_parts" / row), "--recalibrate", "true", *THREADS]) for row in rows]
    run_commands("ablation_e1", out, parts, 2)
    merged = {}
    for split in ("dev", "test"):
        merged[split] = _merge_scores(
            [(MAIN_ROW, out / "e1" / f"scores_{split}.jsonl", f"{ABLATED}/full"),
             *[(row, root / "e1_parts" / row / f"scores_{split}.jsonl", f"{row}/full") for row in rows]],
            root / "e1" / f"scores_{split}.jsonl")
    cmd = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e1", "--dev_scores", str(root / "e1" / "scores_dev.jsonl"),
           "--test_scores", str(root / "e1" / "scores_test.jsonl"), "--bootstrap", str(p.bootstrap),
           "--out", str(root / "e1" / "eval"), "--recalibrate", "true", *THREADS]
    run_commands("ablation_e1", out, [("e1", cmd)], 1)
    return [*(c for _, c in parts), cmd], {"results": str(root / "e1" / "eval" / "results.json"),
                                           "score_lines": merged}


def stage_ablation_e2(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    root = _dir(out)
    cmds = []
    for row, _ in p.ablations:
        cmds.append((row, e2_command(out, p, f"ablations/e2/{row}", (row,), list(p.e2_composites),
                                     p.e2_episodes_per_task, "[cd]", exports=[root / "exports" / row],
                                     calibration=root / "e1_parts" / row / "calibration.json")))
    run_commands("ablation_e2", out, cmds, 2)
    return [c for _, c in cmds], {"rows": [row for row, _ in p.ablations]}
