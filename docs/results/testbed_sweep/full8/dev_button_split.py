"""Dev button loss of the study's cab (How-ON) and cab_when (How-OFF) exports on the study's dev shards, split into
the steps the training's loss kept under --data.post_event_actions false (d <= 0) and the steps after t* (d > 0)."""
import json
import sys

import numpy as np
import torch

from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset, load_manifest
from prismatic_cab.export.loader import load_exported_policy
from prismatic_cab.models.heads import masked_cross_entropy
from prismatic_cab.models.materialize import get_text_tokenizer
from prismatic_cab.training.dev_pass import dev_example_indices

S = "/work/exp/full/study"
torch.set_num_threads(1)
out = {}
for name in ("cab", "cab_when"):
    policy = load_exported_policy(f"{S}/exports/{name}")
    cfg = policy.cfg if hasattr(policy, "cfg") else None
    run = json.load(open(f"{S}/exports/{name}/config.json"))
    m = run["model"]
    tok = get_text_tokenizer(policy.model_cfg) if hasattr(policy, "model_cfg") else None
    from prismatic_cab.conf.model import ModelConfig
    import draccus
    mcfg = draccus.decode(ModelConfig, m)
    tok = get_text_tokenizer(mcfg)
    window = int(load_manifest(f"{S}/data/dev_shards")["build"]["crop"]["bpt_window"])
    ds = CropDataset(f"{S}/data/dev_shards", "all", tok, mcfg.num_frames, mcfg.chunk_len, window, mcfg.max_text_len,
                     mcfg.backbone.image_size, seed=7, t_star_jitter=0)
    idx = dev_example_indices(len(ds), 512, 7)
    col = Collator(tok.pad_id)
    sums = {"pre": [0.0, 0], "post": [0.0, 0]}
    with torch.no_grad():
        for k in range(0, len(idx), 32):
            batch = col([ds[int(i)] for i in idx[k:k + 32]])
            o = policy(batch)
            post = batch.event_offset > 0
            for part, mask in (("pre", batch.step_mask & ~post), ("post", batch.step_mask & post)):
                s, c = masked_cross_entropy(o.button_logits, batch.button_ids, mask)
                sums[part][0] += float(s); sums[part][1] += int(c)
    out[name] = {p: {"loss": v[0] / max(v[1], 1), "targets": v[1]} for p, v in sums.items()}
    print(name, out[name], flush=True)
json.dump(out, open("/work/exp/full/probes/dev_button_split.json", "w"), indent=1)
