"""Offline action probe of an export on dev shards (teacher-forced, decision step = chunk position 0), per task.

Why: tells "the head cannot read the frames" from "it reads them on expert states but drifts in closed loop".
For each task: joint-argmax button accuracy; on lines whose label presses attack / inventory / use: the head's
marginal P(key) and how often the joint argmax presses it; on lines whose label turns |yaw| >= 2 bins: how often
the joint argmax's yaw has the label's sign, and the marginal-yaw mode's.
usage: probe_actions.py EXPORT DEV_SHARDS [N]
"""
import json, sys
from collections import defaultdict
import numpy as np, torch
from prismatic_cab.actions.buttons import ButtonCodec, ENV_BUTTON_KEYS
from prismatic_cab.actions.camera import MuLawCameraQuantizer
from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.training.dev_pass import dev_example_indices

export, root = sys.argv[1], sys.argv[2]
n = int(sys.argv[3]) if len(sys.argv) > 3 else 1024
torch.set_num_threads(1)
ep = EvalPolicy.load(export)
pol = ep.policy.eval()
ds = CropDataset(root, "all", ep.text_tokenizer, 4, 6, 20, 48, ep.preprocessing.frame_size, seed=7)
idx = dev_example_indices(len(ds), n, 7)
codec = ButtonCodec()
keys = codec.decode(np.arange(codec.num_classes))            # (4321, 20)
col = {k: i for i, k in enumerate(ENV_BUTTON_KEYS)}
bins = 21; null = bins // 2
deg = MuLawCameraQuantizer().undiscretize(np.arange(bins))   # bin centre in degrees
stats = defaultdict(lambda: defaultdict(list))
collate = Collator(ep.text_tokenizer.pad_id)
with torch.no_grad():
    for s in range(0, len(idx), 16):
        rows = idx[s:s + 16]
        batch = collate([ds[int(i)] for i in rows])
        out = pol(batch)
        bp = out.button_logits[:, 0].float().softmax(-1).numpy()
        mp = out.mouse_logits[:, 0].float().softmax(-1).numpy().reshape(-1, bins, bins)   # (pitch, yaw)
        bl = batch.button_ids[:, 0].numpy(); ml = batch.mouse_ids[:, 0].numpy()
        valid = batch.step_mask[:, 0].numpy()
        for j, i in enumerate(rows):
            if not valid[j]:
                continue
            task = ds.task_of(int(i)); st = stats[task]
            st["button_acc"].append(bp[j].argmax() == bl[j])
            lab = keys[bl[j]]; arg = keys[bp[j].argmax()]
            for k in ("attack", "inventory", "use", "forward"):
                if lab[col[k]]:
                    st[f"{k}_p"].append(float(bp[j] @ keys[:, col[k]]))
                    st[f"{k}_argmax"].append(bool(arg[col[k]]))
            yaw = deg[ml[j] % bins]
            if abs(yaw) >= 3.0:   # a real turn: 2.5 sd of the expert's N(0, 1.2) jitter
                jy = deg[int(mp[j].reshape(-1).argmax()) % bins]
                my = deg[int(mp[j].sum(0).argmax())]
                ey = float(mp[j].sum(0) @ deg)
                st["yaw_sign_joint"].append(np.sign(jy) == np.sign(yaw))
                when = "early" if int(ds.examples[int(i)][1]) < 4 else "later"   # the stack is padded at t < 3
                st[f"yaw_sign_joint_{when}"].append(np.sign(jy) == np.sign(yaw))
                if abs(yaw - 8.0) < 3.5:   # a search turn (SEARCH_TURN 8 + jitter)
                    st[f"search_turn_sign_joint_{when}"].append(jy > 0)
                st["yaw_sign_marginal"].append(np.sign(my) == np.sign(yaw))
                st["yaw_sign_mean"].append(np.sign(ey) == np.sign(yaw))
                st["yaw_label_positive"].append(yaw > 0)
                st["yaw_abs_err_joint"].append(abs(jy - yaw))
report = {t: {k: (round(float(np.mean(v)), 3), len(v)) for k, v in sorted(st.items())} for t, st in sorted(stats.items())}
print(json.dumps({"export": export, "dev_shards": root, "examples": int(len(idx)), "by_task": report}, indent=1))
