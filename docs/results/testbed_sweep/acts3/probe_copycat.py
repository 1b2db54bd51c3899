"""Copycat probe of an export on dev shards (teacher-forced, decision step = chunk position 0), per task.

Why: behaviour cloning from stacked frames can learn to copy the previous action (visible as motion between the
frames) instead of reading the scene; such a policy is right wherever the expert keeps doing what it did and wrong
exactly where the expert changes action -- where closed-loop control is decided (stop turning when the target is
centred, press the key once). For each task, over dev examples whose previous line lies in the segment:
- button: joint-argmax accuracy on lines whose label repeats the previous line's ("keep") and on lines where it
  changes ("change"), and on "change" lines how often the argmax is the previous line's label ("copies");
- yaw: on lines after a real turn (previous |yaw| >= 3 degrees) where the expert stops turning (|yaw| < 3) or turns
  the other way, how often the joint mode keeps turning the previous way ("keeps turning"), against lines where the
  expert goes on turning.
usage: probe_copycat.py EXPORT DEV_SHARDS [N]
"""
import json, sys
from collections import defaultdict
import numpy as np, torch
from prismatic_cab.actions.camera import MuLawCameraQuantizer
from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.training.dev_pass import dev_example_indices

export, root = sys.argv[1], sys.argv[2]
n = int(sys.argv[3]) if len(sys.argv) > 3 else 2048
torch.set_num_threads(2)
ep = EvalPolicy.load(export)
pol = ep.policy.eval()
F = ep.num_frames
ds = CropDataset(root, "all", ep.text_tokenizer, F, 6, 20, 48, ep.preprocessing.frame_size, seed=7)
idx = [int(i) for i in dev_example_indices(len(ds), n, 7)
       if ds.examples[int(i)][1] > ds.segments[int(ds.examples[int(i)][0])]["meta"]["start"]]
bins = 21
deg = MuLawCameraQuantizer().undiscretize(np.arange(bins))
stats = defaultdict(lambda: defaultdict(list))
collate = Collator(ep.text_tokenizer.pad_id)
with torch.no_grad():
    for b in range(0, len(idx), 16):
        rows = idx[b:b + 16]
        batch = collate([ds[i] for i in rows])
        out = pol(batch)
        bp = out.button_logits[:, 0].float().argmax(-1).numpy()
        mp = out.mouse_logits[:, 0].float().argmax(-1).numpy()
        bl, ml = batch.button_ids[:, 0].numpy(), batch.mouse_ids[:, 0].numpy()
        for j, i in enumerate(rows):
            s, t = (int(x) for x in ds.examples[i])
            seg = ds.segments[s]
            prev_button, prev_mouse = (int(x) for x in ds._actions(s, seg)[t - 1 - seg["meta"]["start"], :2])
            st = stats[ds.task_of(i)]
            kind = "keep" if bl[j] == prev_button else "change"
            st[f"button_acc_{kind}"].append(bp[j] == bl[j])
            if kind == "change":
                st["button_copies_on_change"].append(bp[j] == prev_button)
            prev_yaw, yaw, pred_yaw = deg[prev_mouse % bins], deg[ml[j] % bins], deg[mp[j] % bins]
            if abs(prev_yaw) >= 3.0:
                keeps = np.sign(pred_yaw) == np.sign(prev_yaw) and abs(pred_yaw) >= 3.0
                expert_keeps = np.sign(yaw) == np.sign(prev_yaw) and abs(yaw) >= 3.0
                st["keeps_turning_when_expert_" + ("goes_on" if expert_keeps else "stops")].append(keeps)
report = {t: {k: (round(float(np.mean(v)), 3), len(v)) for k, v in sorted(st.items())} for t, st in sorted(stats.items())}
print(json.dumps({"export": export, "dev_shards": root, "num_frames": F, "examples": len(idx), "by_task": report},
                 indent=1))
