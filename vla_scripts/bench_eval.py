"""Evaluation speed: E1 scoring frames/s on a bank, E2 env-steps/s with the policy in the loop, bootstrap replicates/s.

    python vla_scripts/bench_eval.py [--export runs/demo/export] [--bank runs/demo/bank_test] \
        [--episodes 8] [--e2_steps 200] [--batch_size 16]

Without ``--export`` / ``--bank`` it builds what it needs: tiny random exports of the How-ON and
How-OFF configs, and a small bank of noised-expert episodes. Prints one JSON object; the figures
are throughput, not timing assertions (this box is shared: run it alone).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from prismatic_cab.conf.bench import BenchEvalConfig
from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.util.cli import run_cli


def _tiny_exports(root: Path) -> list[str]:
    import torch

    from prismatic_cab.conf import BPTCompletionConfig, ModelConfig
    from prismatic_cab.data.preprocess import FramePreprocessing
    from prismatic_cab.export.exporter import trainable_state, write_export
    from prismatic_cab.models import get_policy

    out = []
    for how_on in (True, False):
        torch.manual_seed(0)
        policy = get_policy(ModelConfig(completion=BPTCompletionConfig(how_on=how_on)))
        path = root / ("how_on" if how_on else "how_off")
        write_export(policy, trainable_state(policy), FramePreprocessing(224, 90), path, {"source": "bench"})
        out.append(str(path))
    return out


def bench_bootstrap(replicates: int, episodes: int) -> dict:
    from prismatic_cab.eval.core.bootstrap import bootstrap_e1
    from prismatic_cab.eval.core.metrics import E1Indicators

    rng = np.random.default_rng(0)
    tasks = np.array([f"{g}:t{i}" for g in ("craft", "combat", "mine", "smelt") for i in range(8)])
    task_of = tasks[np.arange(episodes) % len(tasks)]
    has_event = rng.random(episodes) < 0.7
    indicators = {}
    for m in range(6):
        hit = has_event & (rng.random(episodes) < 0.7)
        indicators[f"m{m}"] = E1Indicators(has_event, hit | (rng.random(episodes) < 0.4), hit, task_of)
    start = time.perf_counter()
    bootstrap_e1(indicators, n_boot=replicates, seed=0, reference="m0")
    seconds = time.perf_counter() - start
    return {"replicates": replicates, "episodes": episodes, "methods": 6, "seconds": round(seconds, 3),
            "replicates_per_s": round(replicates / seconds, 1)}


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(BenchEvalConfig, argv)
    from prismatic_cab.data.tasks import get_task  # noqa: F401  (registry import before timing)
    from prismatic_cab.eval.closed_loop.envs import TestbedEnv
    from prismatic_cab.eval.closed_loop.rollout import EpisodeSpec, run_episodes
    from prismatic_cab.eval.detection.bank import Bank
    from prismatic_cab.eval.detection.bank_builder import build_bank
    from prismatic_cab.eval.detection.scoring import score_bank
    from prismatic_cab.eval.exported.policy import EvalPolicy

    tmp = Path(tempfile.mkdtemp(prefix="bench_eval_"))
    exports = [cfg.export] if cfg.export else _tiny_exports(tmp)
    bank_dir = cfg.bank
    if not bank_dir:
        bank_dir = str(tmp / "bank")
        build_bank(bank_dir, "test", ["mine:oak_log", "craft:crafting_table"], max(1, cfg.episodes // 2),
                   ["expert:0.2"], horizon=300, progress=False)
    bank = Bank.load(bank_dir)
    bank = Bank(bank.root, bank.split, bank.episodes[: cfg.episodes])
    results = {"bank": bank_dir, "bank_frames": sum(e.length for e in bank.episodes), "e1": {}, "e2": {}}
    for export in exports:
        policy = EvalPolicy.load(export)
        label = f"{policy.name} ({'How-ON' if policy.how_on else 'How-OFF' if policy.is_bpt else policy.head})"
        _, results["e1"][label] = score_bank(policy, bank, batch_size=cfg.batch_size)
        specs = [EpisodeSpec(f"b{i}", ("mine:oak_log",), 2_400_000_000 + i) for i in range(cfg.e2_episodes)]
        _, results["e2"][label] = run_episodes(policy, specs, lambda s: TestbedEnv(s.tasks, max_steps=cfg.e2_steps),
                                               switching="off", batch_size=cfg.e2_episodes)
    results["bootstrap"] = bench_bootstrap(cfg.replicates, cfg.bootstrap_episodes)
    print(json.dumps(results, indent=1))
    return results


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
