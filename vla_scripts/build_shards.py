"""Recordings (VPT contractor format) -> event-centred crop segments -> webdataset shards + manifest.json.

    python vla_scripts/build_shards.py --input DIR --output DIR [--tasks '[mine:oak_log, craft:stick]'] \
        [--workers W] [--strict true]

Rerunning into the same output resumes: finished shards are kept, if the settings and recordings
are the ones the output was started with (else refused; ``--overwrite true`` rebuilds). The last
line printed is a JSON summary (counts, output folder).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from prismatic_cab.conf.data import BuildShardsConfig
from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.data.shards.builder import build_shards
from prismatic_cab.overwatch import get_overwatch
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(BuildShardsConfig, argv)
    log = get_overwatch("build_shards")
    start = time.perf_counter()
    manifest = build_shards(cfg)
    elapsed = time.perf_counter() - start
    summary = {"output": str(Path(cfg.output).resolve()), "seconds": round(elapsed, 2), **manifest["counts"],
               "events": len(manifest["events"]), "shards": len(manifest["shards"])}
    for skip in manifest["skipped"]:
        log.warning(f"skipped {skip['reason']}")
    log.info(f"{summary['events']} events in {summary['shards']} shards -> {summary['output']}")
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
