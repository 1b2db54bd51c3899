"""The published study's banks rebuilt from its score files (t*, task, episode) and its bank pool: each episode's
behaviour is the old builder's independent draw, rng([seed 0, crc32(task), i]) over the pool of study_config.json.
Then the report's two sections that need the banks (study/bank_mixture.py) on them.
usage (repository root): python docs/results/testbed_sweep/acts21/mixture_published.py > mixture_published.md"""
import json
import zlib
from pathlib import Path

import numpy as np

from prismatic_cab.eval.core.calibration_file import CalibrationFile
from prismatic_cab.eval.core.scores_io import read_scores
from prismatic_cab.eval.detection.bank import Bank, BankEpisode
from prismatic_cab.study.bank_mixture import e1_by_kind, e1_by_kind_section, mixture_section

D = Path("docs/results/testbed")
pool = json.loads((D / "study_config.json").read_text())["bank_behaviour"]
ROWS = ["binary", "hazard", "progress", "signed_distance", "cab_when/full", "cab/full", "cab_when/learnable",
        "cab/learnable"]


def drawn(episode: str, task: str) -> str:
    i = int(episode.rsplit("-", 1)[1])
    return pool[int(np.random.default_rng([0, zlib.crc32(task.encode()), i]).integers(len(pool)))]


banks, records = {}, {}
for split in ("dev", "test"):
    records[split] = read_scores(D / f"e1/scores_{split}.jsonl.gz")
    episodes = {r.episode: r for r in records[split] if r.method == "binary"}
    banks[split] = Bank(D, split, tuple(BankEpisode(e, r.task, "", None, drawn(e, r.task), r.t_star, len(r.scores))
                                        for e, r in episodes.items()))
print("\n".join(mixture_section(banks, {"dev": None, "test": None})))
calibration = CalibrationFile.load(D / "e1/calibration.json")
print("\n".join(e1_by_kind_section(e1_by_kind(records["test"], calibration, banks["test"], ROWS))))
