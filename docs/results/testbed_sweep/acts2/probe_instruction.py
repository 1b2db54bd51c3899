"""Does the policy read its instruction? Dev examples scored with their own instruction and with another example's
(rolled by one in the batch): the KL between the two button (and mouse) distributions at the decision step, for
pairs of different tasks vs the same task, and the share of examples whose argmax button changes.
usage: probe_instruction.py EXPORT DEV_SHARDS [N]"""
import json, sys
from dataclasses import replace
import numpy as np, torch
from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.training.dev_pass import dev_example_indices

export, root = sys.argv[1], sys.argv[2]
n = int(sys.argv[3]) if len(sys.argv) > 3 else 512
torch.set_num_threads(1)
ep = EvalPolicy.load(export); pol = ep.policy.eval()
ds = CropDataset(root, "all", ep.text_tokenizer, 4, 6, 20, 48, ep.preprocessing.frame_size, seed=7)
idx = np.random.default_rng(0).permutation(dev_example_indices(len(ds), n, 7))   # mixed tasks per batch
collate = Collator(ep.text_tokenizer.pad_id)
rows = {"different": [], "same": []}
kl = lambda p, q: (p * (p.clamp_min(1e-12).log() - q.clamp_min(1e-12).log())).sum(-1)   # noqa: E731
with torch.no_grad():
    for s in range(0, len(idx), 16):
        sel = idx[s:s + 16]
        batch = collate([ds[int(i)] for i in sel])
        tasks = [ds.task_of(int(i)) for i in sel]
        swapped = replace(batch, text_ids=batch.text_ids.roll(1, 0), text_mask=batch.text_mask.roll(1, 0))
        a, b = pol(batch), pol(swapped)
        pb, qb = a.button_logits[:, 0].float().softmax(-1), b.button_logits[:, 0].float().softmax(-1)
        pm, qm = a.mouse_logits[:, 0].float().softmax(-1), b.mouse_logits[:, 0].float().softmax(-1)
        kb, km = kl(pb, qb), kl(pm, qm)
        flip = pb.argmax(-1) != qb.argmax(-1)
        for j in range(len(sel)):
            if batch.step_mask[j, 0]:
                key = "same" if tasks[j] == tasks[j - 1] else "different"
                rows[key].append((float(kb[j]), float(km[j]), bool(flip[j])))
out = {k: {"pairs": len(v), "kl_button": round(float(np.mean([r[0] for r in v])), 4),
           "kl_mouse": round(float(np.mean([r[1] for r in v])), 4),
           "argmax_button_changes": round(float(np.mean([r[2] for r in v])), 3)} for k, v in rows.items() if v}
print(json.dumps({"export": export, "examples": int(len(idx)), **out}))
