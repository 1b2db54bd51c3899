"""The study's raw result files, linked from its report so a published copy can be recomputed (issue 18, §6).

Why: a table is a claim; the per-step E1 scores of every method row on the dev and test banks, the frozen
calibration, the E2 episode logs and the study's configuration let anyone rerun ``evaluate.py --mode e1`` from
the repository alone and get Table 1 back (``results.json`` equal, measured). The report links each file, so
``report.publish`` copies it beside ``docs/results/testbed.md``. The score files are linked gzip-compressed
(``scores_<split>.jsonl.gz``, which ``evaluate.py`` reads directly): written here beside the plain ones,
deterministically (no name, no time in the gzip header), so a rerun of the report rewrites the same bytes.
"""

from __future__ import annotations

import gzip
from pathlib import Path

from prismatic_cab.eval.core.results import E1Results
from prismatic_cab.util.io import atomic_write_bytes

#: every raw file the report links, relative to the study folder
RAW_FILES = ("e1/scores_dev.jsonl.gz", "e1/scores_test.jsonl.gz", "e1/calibration.json", "e1/results.json",
             "e2/episodes.jsonl", "e2_single/episodes.jsonl", "study_config.json")


def pack_scores(out: Path) -> list[Path]:
    """Write ``e1/scores_{dev,test}.jsonl.gz`` from the E1 stage's plain score files; the paths written."""
    written = []
    for split in ("dev", "test"):
        src = out / "e1" / f"scores_{split}.jsonl"
        if not src.is_file():
            raise FileNotFoundError(f"{src}: the E1 stage's {split} score file is missing (rerun the e1 stage)")
        written.append(atomic_write_bytes(src.with_name(src.name + ".gz"), gzip.compress(src.read_bytes(), mtime=0)))
    return written


def raw_files_section(out: Path, e1: E1Results) -> list[str]:
    """The report's "Raw files" section (after packing the score files) and the command that recomputes Table 1."""
    pack_scores(out)
    missing = [name for name in RAW_FILES if not (out / name).is_file()]
    if missing:
        raise FileNotFoundError(f"{out}: raw result files missing: {', '.join(missing)}")
    L = ["", "## Raw files", "",
         "Everything Table 1 and the E2 tables are computed from (links relative to this report):", ""]
    L += [f"- [{name}]({name})" for name in RAW_FILES]
    L += ["", "Recompute Table 1 from them (the same calibration rule, bootstrap replicates and seed as above; "
          "`results.json` comes back equal):", "", "```",
          "python vla_scripts/evaluate.py --mode e1 --dev_scores <folder>/e1/scores_dev.jsonl.gz "
          f"--test_scores <folder>/e1/scores_test.jsonl.gz --calibrate_by {e1.calibrated_by} "
          f"--bootstrap {e1.n_bootstrap} --seed {e1.seed} --out /tmp/e1_again", "```",
          "", "where `<folder>` is the folder these links point into (`docs/results/testbed` once published)."]
    return L
