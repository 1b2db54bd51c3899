"""What an export does at the first step of an episode (decision step t = 0 of the dev recordings), per task.

Why: craft must press the inventory key at t = 0 and every other task starts with a search turn; at t = 0 the
frame stack is the first frame repeated, so only the instruction tells the tasks apart. Prints, per task, the share
of t = 0 examples whose joint-argmax button is the label, the mean P(label), the mean top-3 button classes, and the
mean P(label) when the same frames come with each task's first instruction instead (does the instruction decide?).
usage: probe_start.py EXPORT DEV_SHARDS
"""
import json, sys
from collections import defaultdict
import numpy as np, torch
from prismatic_cab.actions.buttons import ButtonCodec, ENV_BUTTON_KEYS
from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset
from prismatic_cab.data.tasks import get_task
from prismatic_cab.eval.exported.policy import EvalPolicy

export, root = sys.argv[1], sys.argv[2]
torch.set_num_threads(1)
ep = EvalPolicy.load(export)
pol = ep.policy.eval()
ds = CropDataset(root, "all", ep.text_tokenizer, ep.num_frames, 6, 20, 48, ep.preprocessing.frame_size, seed=7)
idx = [i for i, (s, t) in enumerate(ds.examples) if t == 0]
codec = ButtonCodec()
keys = codec.decode(np.arange(codec.num_classes))
def name(b):
    pressed = [k for k, on in zip(ENV_BUTTON_KEYS, keys[b]) if on]
    return "+".join(pressed) or "none"
stats = defaultdict(lambda: defaultdict(list))
collate = Collator(ep.text_tokenizer.pad_id)
with torch.no_grad():
    for b in range(0, len(idx), 16):
        rows = idx[b:b + 16]
        batch = collate([ds[i] for i in rows])
        probs = pol(batch).button_logits[:, 0].float().softmax(-1).numpy()
        for j, i in enumerate(rows):
            st, label = stats[ds.task_of(i)], int(batch.button_ids[j, 0])
            st["argmax_is_label"].append(probs[j].argmax() == label)
            st["p_label"].append(probs[j][label])
            st["labels"].append(name(label))
            st["probs"].append(probs[j])
        tasks = sorted({ds.task_of(i) for i in idx})
        for other in tasks:
            items = [ds[i] for i in rows]
            for item in items:
                item["text_ids"] = ep.text_tokenizer.encode_instruction(get_task(other).instructions[0], 48)
            swapped = pol(collate(items)).button_logits[:, 0].float().softmax(-1).numpy()
            for j, i in enumerate(rows):
                stats[ds.task_of(i)][f"p_label_with_{other}"].append(swapped[j][int(batch.button_ids[j, 0])])
report = {}
for task, st in sorted(stats.items()):
    mean = np.mean(st["probs"], 0)
    top = np.argsort(-mean)[:3]
    report[task] = {"examples": len(st["p_label"]), "argmax_is_label": round(float(np.mean(st["argmax_is_label"])), 3),
                    "mean_p_label": round(float(np.mean(st["p_label"])), 3),
                    "labels": sorted(set(st["labels"])), "mean_top3": [(name(int(b)), round(float(mean[b]), 3)) for b in top],
                    **{k: round(float(np.mean(v)), 3) for k, v in st.items() if k.startswith("p_label_with_")}}
print(json.dumps({"export": export, "num_frames": ep.num_frames, "by_task": report}, indent=1))
