"""The trainer's own dev pass (training/dev_pass.py, this commit's) on a finished run's export, so rows trained by
older code are compared with today's dev metrics. usage: dev_pass_again.py RUN_DIR EXPORT DEV_SHARDS
(a single process; its record must equal the run's last logged dev record when the code is the run's)."""
import json
import os
import sys
from pathlib import Path

import draccus
import torch

from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset
from prismatic_cab.export.loader import load_exported_policy
from prismatic_cab.models.materialize import get_text_tokenizer
from prismatic_cab.training.checkpoint import read_train_state, resolve_latest
from prismatic_cab.training.dev_pass import DevPass
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.labels import dataset_bpt_window

run, export, dev_shards = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
os.environ.setdefault("MASTER_ADDR", "127.0.0.1")
os.environ.setdefault("MASTER_PORT", "29533")
cfg = draccus.decode(TrainConfig, read_train_state(resolve_latest(run / "checkpoints" / "latest"))["config"])
ctx = init_distributed("cpu", "gloo")
try:
    tokenizer = get_text_tokenizer(cfg.model)
    dataset = CropDataset(dev_shards, cfg.dev_split, tokenizer, cfg.model.num_frames, cfg.model.chunk_len,
                          dataset_bpt_window(cfg), cfg.model.max_text_len, cfg.model.backbone.image_size,
                          seed=cfg.seed, drop_null_actions=cfg.data.drop_null_actions, t_star_jitter=0,
                          post_event_actions=cfg.data.post_event_actions, no_event_actions=cfg.data.no_event_actions)
    # one process takes the run's global dev batch (per_device x world size) so the padding is the run's
    cfg.per_device_batch_size *= 2
    dev = DevPass(cfg, ctx, dataset, Collator(tokenizer.pad_id), cfg.model.completion.head_id == "bpt")
    torch.manual_seed(0)
    record = dev.run(load_exported_policy(export), cfg.max_steps)
    print(json.dumps({"run": str(run), "export": str(export), "dev_shards": dev_shards, **record}))
finally:
    ctx.teardown()
