"""Pooled step AUROC / AP of each method of an E1 score file, with every task and with one task group left out.

    python without_group.py SCORES [GROUP]   (GROUP default craft)

Why: the per-task lines of ``score_regions.py --by_task`` show one group ranking near chance; this says how much of
the pooled figure that group costs. Numpy only (the package's own ``step_metrics``).
"""
import json
import sys

from prismatic_cab.eval.core.scores_io import group_by_method, read_scores
from prismatic_cab.eval.core.step_ranking import step_metrics

path, group = sys.argv[1], (sys.argv[2] if len(sys.argv) > 2 else "craft")
for method, records in sorted(group_by_method(read_scores(path)).items()):
    kept = [r for r in records if r.task.split(":")[0] != group]
    every, rest = (step_metrics([r.scores for r in rs], [r.t_star for r in rs]) for rs in (records, kept))
    print(json.dumps({"method": method, "left_out": group, "episodes": [len(records), len(kept)],
                      "auroc": [round(every["auroc"], 3), round(rest["auroc"], 3)],
                      "ap": [round(every["ap"], 3), round(rest["ap"], 3)]}))
