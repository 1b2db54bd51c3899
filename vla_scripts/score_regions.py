"""Where each method's step ranking fails: in-window steps against early / late / no-event steps, per method.

    python vla_scripts/score_regions.py --scores runs/learn/e1/scores_test.jsonl [--methods '[cab/full, binary]'] \
        [--by_task true]

Reads an E1 score file (``evaluate.py`` writes ``scores_dev.jsonl`` / ``scores_test.jsonl``) and prints one JSON
line per method: steps and mean score per region and the AUROC of the window against each other region
(``prismatic_cab.eval.core.step_regions``). ``--by_task true`` adds one line per (method, task), each with its own
``step_auroc`` (window against every other step of that task): one global theta meets every task's score scale,
so a task whose window never rises above the others' post-event stretch shows here. Numpy only: no model is loaded.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import ScoreRegionsConfig
from prismatic_cab.eval.core.scores_io import group_by_method, read_scores
from prismatic_cab.eval.core.step_ranking import step_metrics
from prismatic_cab.eval.core.step_regions import region_summary
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(ScoreRegionsConfig, argv)
    by_method = group_by_method(read_scores(cfg.scores))
    unknown = sorted(set(cfg.methods) - set(by_method))
    if unknown:
        raise ValueError(f"methods: {unknown} not in {cfg.scores} (it has {sorted(by_method)})")
    out = {}
    for method in cfg.methods or sorted(by_method):
        recs = by_method[method]
        out[method] = region_summary([r.scores for r in recs], [r.t_star for r in recs])
        print(json.dumps({"method": method, **out[method]}))
        if cfg.by_task:
            for task in sorted({r.task for r in recs}):
                part = [r for r in recs if r.task == task]
                row = region_summary([r.scores for r in part], [r.t_star for r in part])
                row["step_auroc"] = step_metrics([r.scores for r in part], [r.t_star for r in part])["auroc"]
                out[f"{method}|{task}"] = row
                print(json.dumps({"method": method, "task": task, **row}))
    return out


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
