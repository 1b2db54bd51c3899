"""Which BPT window the training data's labels use: the head's own, or the window the shards were cut for.

Why: the trainer used ``getattr(cfg.model.completion, "K", 20)``, silently mixing the BPT radius,
the regression score radius and a made-up 20. The BPT head names its window (``model.completion.K``);
the baselines read no BPT label (How-OFF wiring), so their batches' BPT ids are computed with the
crop window recorded in the shard manifest (``build.crop.bpt_window``): explicit, and the same
for every baseline trained on the same shards.
"""

from __future__ import annotations

from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.data.dataset import load_manifest


def dataset_bpt_window(cfg: TrainConfig) -> int:
    window = cfg.model.completion.bpt_label_window
    if window is not None:
        return window
    manifest = load_manifest(cfg.shard_root)
    try:
        return int(manifest["build"]["crop"]["bpt_window"])
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{cfg.shard_root}/manifest.json: no build.crop.bpt_window (rebuild the shards)") from None
