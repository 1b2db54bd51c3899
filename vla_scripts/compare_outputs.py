"""Byte-compare the results of two runs of the same command (a study folder, a demo folder, an evaluation out).

    python vla_scripts/compare_outputs.py --before runs/study_a --after runs/study_b

Why: a refactor must not change a single result (issue 19). This lists every result file of ``before`` --
tables (``*.md``), ``results.json``, ``calibration.json``, score files, episode records, audit, reliability and
the select choice -- and reports each one that is missing in ``after`` or differs, with its first differing line.
Files that hold wall times, absolute paths or process logs by design (``speed.json``, ``config*.json``,
``study_config.json``, ``.done``, ``.lock``, ``logs/``, ``metrics.jsonl``) are not results and are skipped; each
run's own folder, where a result names it (a path, or the report title's folder name), is read as ``<run>``, and
JSON lines holding a measured speed (``samples_per_s``, ``seconds``) are skipped. Hashes of files that embed the
folder path (E2's ``calibration_sha256``) still differ between two folders: run both into the same path to compare
those (move the first away before the second run);
``report.md``'s wall-time table and run header are skipped line-wise (lines naming seconds, UTC times or paths).
Prints one JSON line; exits 1 if anything differs.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import CompareOutputsConfig

RESULT_NAMES = ("results.json", "calibration.json", "choice.json", "reliability.json", "audit.jsonl",
                "episodes.jsonl", "reference.jsonl", "scores_dev.jsonl", "scores_test.jsonl", "learn.json")
#: report lines that carry wall time, dates or absolute paths by design
VOLATILE_LINE = re.compile(r"\d+(\.\d+)? ?(s|min)\b|UTC|/tmp/|/work/|runs/|seconds|commit:? `?[0-9a-f]{7}"
                           r"|\d{4}-\d\d-\d\dT\d\d:\d\d")
#: JSON lines (``indent``-formatted files) that carry a speed measured by the run, not a result
VOLATILE_JSON_LINE = re.compile(r'^\s*"(samples_per_s|seconds|wall_s|wall_seconds)": ')


def result_files(root: Path) -> list[Path]:
    """Every result file under ``root`` (relative paths), sorted."""
    keep = []
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root)
        if not p.is_file() or "logs" in rel.parts or "checkpoints" in rel.parts:
            continue
        if p.name in RESULT_NAMES or p.suffix == ".md":
            keep.append(rel)
    return keep


def first_difference(a: Path, b: Path, roots: tuple[Path, Path]) -> str | None:
    """None if the files match (for ``*.md``: outside volatile lines), else the first differing line. The two
    runs' own folders (absolute paths inside provenance fields) are compared as equal."""
    la = a.read_text().replace(str(roots[0].resolve()), "<run>").replace(f"({roots[0].resolve().name})", "(<run>)")
    lb = b.read_text().replace(str(roots[1].resolve()), "<run>").replace(f"({roots[1].resolve().name})", "(<run>)")
    la, lb = la.splitlines(), lb.splitlines()
    volatile = VOLATILE_LINE if a.suffix == ".md" else VOLATILE_JSON_LINE
    la, lb = ([x for x in lines if not volatile.search(x)] for lines in (la, lb))
    for i, (x, y) in enumerate(zip(la, lb)):
        if x != y:
            return f"line {i + 1}: {x[:120]!r} != {y[:120]!r}"
    return None if len(la) == len(lb) else f"{len(la)} lines != {len(lb)} lines"


def main(argv: Sequence[str]) -> int:
    cfg = parse_cli(CompareOutputsConfig, argv)
    before, after = Path(cfg.before), Path(cfg.after)
    files = result_files(before)
    missing = [str(f) for f in files if not (after / f).is_file()]
    differ = {}
    for f in files:
        if (after / f).is_file() and (d := first_difference(before / f, after / f, (before, after))):
            differ[str(f)] = d
    print(json.dumps({"compared": len(files) - len(missing), "missing": missing, "differ": differ}))
    return 1 if missing or differ or not files else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
