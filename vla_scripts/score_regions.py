"""Where each method's step ranking fails: in-window steps against early / late / no-event steps, per method.

    python vla_scripts/score_regions.py --scores runs/learn/e1/scores_test.jsonl [--methods '[cab/full, binary]'] \
        [--by_task true] [--bank runs/study/banks/test]

Reads an E1 score file (``evaluate.py`` writes ``scores_dev.jsonl`` / ``scores_test.jsonl``) and prints one JSON
line per method: steps and mean score per region and the AUROC of the window against each other region
(``prismatic_cab.eval.core.step_regions``), and the window against the late steps by their distance t - t*
(``late_by_distance``: does the ranking fail only past the training crops' end?). ``--by_task true`` adds one
line per (method, task), each with its own ``step_auroc`` (window against every other step of that task): one
global theta meets every task's score scale, so a task whose window never rises above the others' post-event
stretch shows here. ``--bank`` (the bank the scores
were computed on) adds one line per (method, source) of the no-event episodes, a source being the episode's behaviour
kind and task group (``expert/craft``, ``export/craft``: a trained policy's failing craft rollouts), with the AUROC of
all window steps against that source's steps. Numpy only: no model is loaded.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import ScoreRegionsConfig
from prismatic_cab.eval.core.scores_io import group_by_method, read_scores
from prismatic_cab.eval.core.step_ranking import step_metrics
from prismatic_cab.eval.core.step_regions import late_by_distance, no_event_by_source, region_summary
from prismatic_cab.eval.detection.bank import Bank
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(ScoreRegionsConfig, argv)
    by_method = group_by_method(read_scores(cfg.scores))
    unknown = sorted(set(cfg.methods) - set(by_method))
    if unknown:
        raise ValueError(f"methods: {unknown} not in {cfg.scores} (it has {sorted(by_method)})")
    source = episode_sources(cfg.bank, by_method) if cfg.bank else None
    out = {}
    for method in cfg.methods or sorted(by_method):
        recs = by_method[method]
        out[method] = region_summary([r.scores for r in recs], [r.t_star for r in recs])
        out[method]["late_by_distance"] = late_by_distance([r.scores for r in recs], [r.t_star for r in recs])
        print(json.dumps({"method": method, **out[method]}))
        if cfg.by_task:
            for task in sorted({r.task for r in recs}):
                part = [r for r in recs if r.task == task]
                row = region_summary([r.scores for r in part], [r.t_star for r in part])
                row["step_auroc"] = step_metrics([r.scores for r in part], [r.t_star for r in part])["auroc"]
                out[f"{method}|{task}"] = row
                print(json.dumps({"method": method, "task": task, **row}))
        if source is not None:
            split = no_event_by_source([r.scores for r in recs], [r.t_star for r in recs],
                                       [source[r.episode] for r in recs])
            for name, row in split.items():
                out[f"{method}|no_event:{name}"] = row
                print(json.dumps({"method": method, "no_event_source": name, **row}))
    return out


def episode_sources(bank_dir: str, by_method: dict) -> dict[str, str]:
    """Episode -> "<behaviour kind>/<task group>" from the bank's ``bank.json`` (every scored episode must be there)."""
    bank = Bank.load(bank_dir)
    source = {e.recording: f"{e.behaviour.split(':')[0]}/{e.group}" for e in bank.episodes}
    missing = sorted({r.episode for recs in by_method.values() for r in recs} - set(source))
    if missing:
        raise ValueError(f"bank: {len(missing)} scored episode(s) are not in {bank_dir} (first: {missing[0]!r}); "
                         "give the bank the scores were computed on")
    return source


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
