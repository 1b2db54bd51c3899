"""Model smoke run (the main job until the training stack lands): a few AdamW steps + one policy call.

    python vla_scripts/smoke.py --config_path configs/cab_tiny.yaml --steps 30

Builds the policy from the config (tiny: seeded random init, no network), fits a handful of
synthetic batches, times one forward+backward, runs KV-cached inference and prints a JSON summary
as its last line (also written to ``<run_dir>/smoke.json``). This checks the model end to end; it
is not a training run on real data.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Sequence

import torch
from tqdm import tqdm

from prismatic_cab.conf import parse_cli
from prismatic_cab.conf.scripts import SmokeConfig
from prismatic_cab.data.synthetic import synthetic_batch
from prismatic_cab.models import get_policy, get_text_tokenizer
from prismatic_cab.overwatch import get_overwatch
from prismatic_cab.util.cli import run_cli
from prismatic_cab.util.io import atomic_write_json


def main(argv: Sequence[str]) -> dict[str, object]:
    cfg = parse_cli(SmokeConfig, argv)
    log = get_overwatch("smoke")
    torch.manual_seed(cfg.seed)
    policy = get_policy(cfg.model)
    tokenizer = get_text_tokenizer(cfg.model)
    batches = [synthetic_batch(cfg.model, tokenizer, cfg.batch_size, seed=cfg.seed + i) for i in range(cfg.num_batches)]
    params = [p for p in policy.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=0.1)

    def step(batch) -> dict[str, float]:
        optimizer.zero_grad(set_to_none=True)
        parts = policy.loss(policy(batch), batch)
        parts.mean().backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimizer.step()
        return {"loss": float(parts.mean().detach()), **parts.part_means()}

    log.info(f"smoke run: {cfg.model.backbone.backbone_id} / {cfg.model.completion.head_id}, {cfg.steps} steps")
    history = []
    start = time.perf_counter()
    for i in tqdm(range(cfg.steps), desc="smoke", disable=not sys.stderr.isatty()):
        history.append(step(batches[i % len(batches)]))
    elapsed = time.perf_counter() - start

    policy.eval()
    with torch.no_grad():
        pred = policy.predict(batches[0].frames, batches[0].text_ids, batches[0].text_mask, greedy=True)
    first_action = policy.action_tokenizer.decode(int(pred.button_ids[0, 0]), int(pred.mouse_ids[0, 0]))
    summary = {
        "config": {"backbone": cfg.model.backbone.backbone_id, "completion": cfg.model.completion.head_id},
        "first": history[0],
        "last": history[-1],
        "seconds_per_step": elapsed / max(cfg.steps, 1),
        "prediction": {
            "completion_score": pred.completion_score[0].tolist(),
            "button_ids": pred.button_ids[0].tolist(),
            "mouse_ids": pred.mouse_ids[0].tolist(),
            "first_action_pressed": sorted(k for k, v in first_action.items() if k != "camera" and v),
            "first_action_camera": [float(x) for x in first_action["camera"]],
        },
    }
    out = atomic_write_json(Path(cfg.run_dir) / "smoke.json", summary)
    log.info(f"loss {history[0]['loss']:.3f} -> {history[-1]['loss']:.3f}; summary written to {out}")
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
