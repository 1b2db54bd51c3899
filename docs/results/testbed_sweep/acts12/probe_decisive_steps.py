"""The policy queried on the observable expert's own closed-loop states, any task (the expert acts; at each step the
policy's greedy first action is read from the same preprocessed frame), scored per button and per place (GUI open or not): of the steps where the
expert presses a key, how often the policy presses it too (recall), and how often the policy presses it where the
expert does not (false press rate). The decisive steps of combat (attack with the mob in the crosshair) and smelt
(use facing the furnace) are the expert's rare presses. Camera agreement: the signs of pitch and yaw where the expert
turns, and the sign of yaw alone where it turns outside a GUI. Beside the greedy presses, each key's probability under the joint button head (the mass of the button
classes that hold it) and its AUROC over the steps of one place: does the policy rank the expert's press steps
highest even where the argmax never presses? Recording stops at the expert's first success. usage: probe_decisive_steps.py EXPORT TASK N_EPISODES STEPS"""
import json
import sys
from collections import Counter

import numpy as np
import torch

from prismatic_cab.eval.closed_loop.envs import TestbedEnv, instruction_of
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.sim.experts import make_expert
from prismatic_cab.sim.seeds import episode_seed


torch.set_num_threads(1)
export, task, n, steps = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
pol = EvalPolicy.load(export)
decode = pol.policy.action_tokenizer.decode
if pol.policy.cfg.button_head != "joint":
    raise SystemExit(f"{export}: the probe reads a joint button head, this export's is {pol.policy.cfg.button_head!r}")
class_keys = [set(k for k, v in decode(b, 0).items() if k != "camera" and int(v))
              for b in range(pol.policy.action_tokenizer.num_buttons)]
all_keys = sorted(set().union(*class_keys))
holds = {k: torch.tensor([k in ks for ks in class_keys]) for k in all_keys}
scored = []        # (place, key, expert pressed, policy probability)


def keys(action):
    return sorted(k for k, v in action.items() if k != "camera" and int(v))


both, expert_only, policy_only, expert_steps = Counter(), Counter(), Counter(), Counter()
turn_steps = turn_agree = yaw_steps = yaw_agree = 0
yaw_signs, policy_yaw_signs = Counter(), Counter()     # the expert's and the policy's yaw signs where the expert turns
deliberate = Counter()     # (expert yaw sign, policy yaw sign) where the expert turns by >= 2 degrees (its jitter: sd 1.2)
successes, ep_lengths = 0, []
for i in range(n):
    env = TestbedEnv((task,), max_steps=steps)
    frame = env.reset(episode_seed("test", 0, i))
    expert, history = make_expert(env.env, seed=i, view="observable"), []
    ids, mask = pol.encode_instructions([instruction_of(task)])
    for t in range(steps):
        history = (history + [pol.preprocessing.from_render(frame.rgb, frame.gui_open, frame.cursor_xy)])[-pol.num_frames:]
        frames = torch.as_tensor(np.stack([pol.stack_frames(history)]))
        pred = pol.policy.predict(frames, ids, mask, chunk_len=1, greedy=False, greedy_actions=True,
                                  generator=torch.Generator().manual_seed(t))
        mine = decode(int(pred.button_ids[0, 0]), int(pred.mouse_ids[0, 0]))
        action = expert()
        e, p = set(keys(action)), set(keys(mine))
        probs = torch.softmax(pred.button_logits[0, 0].float(), -1)
        scored += [("gui" if frame.gui_open else "world", k, k in e, float(probs[holds[k]].sum())) for k in all_keys]
        where = "gui" if frame.gui_open else "world"
        for k in e | p:
            (both if k in e and k in p else expert_only if k in e else policy_only)[(where, k)] += 1
        expert_steps.update(["all", where])
        ec, pc = np.sign(np.asarray(action["camera"], float)), np.sign(np.asarray(mine["camera"], float))
        if np.any(ec != 0):
            turn_steps += 1
            turn_agree += int(np.all(ec == pc))
        if ec[1] != 0 and not frame.gui_open:       # camera is [pitch, yaw]; in the world, yaw is the search
            yaw_steps += 1
            yaw_agree += int(ec[1] == pc[1])
            yaw_signs[int(ec[1])] += 1
            policy_yaw_signs[int(pc[1])] += 1
            if abs(float(action["camera"][1])) >= 2.0:
                deliberate[f"expert {int(ec[1]):+d} policy {int(pc[1]):+d}"] += 1
        frame = env.step(action)
        if env.first_success[0] is not None:
            successes += 1
            break
    ep_lengths.append(t + 1)
steps_total = expert_steps["all"]


def auroc(pos: list[float], neg: list[float]) -> float | None:
    """P(a press step's probability > a non-press step's), ties half."""
    if not pos or not neg:
        return None
    a, b = np.asarray(pos)[:, None], np.asarray(neg)[None, :]
    return round(float((a > b).mean() + 0.5 * (a == b).mean()), 3)


ranking = {}
for w, k in sorted({(w, k) for w, k, pressed, _ in scored if pressed}):
    pos = [q for w2, k2, pressed, q in scored if (w2, k2) == (w, k) and pressed]
    neg = [q for w2, k2, pressed, q in scored if (w2, k2) == (w, k) and not pressed]
    ranking[f"{w}:{k}"] = {"auroc": auroc(pos, neg), "mean_prob_at_presses": round(float(np.mean(pos)), 3),
                           "mean_prob_elsewhere": round(float(np.mean(neg)), 3) if neg else None}
per_key = {f"{w}:{k}": {"expert_presses": both[w, k] + expert_only[w, k], "policy_also": both[w, k],
                        "recall": round(both[w, k] / max(1, both[w, k] + expert_only[w, k]), 3),
                        "policy_false_presses": policy_only[w, k],
                        "false_press_rate": round(policy_only[w, k] / max(1, expert_steps[w] - both[w, k]
                                                                            - expert_only[w, k]), 3)}
           for w, k in sorted(set(both) | set(expert_only) | set(policy_only))}
print(json.dumps({"export": export, "task": task, "episodes": n, "expert_successes": successes,
                  "episode_lengths": ep_lengths, "steps": steps_total, "gui_steps": expert_steps["gui"], "per_key": per_key, "press_probability": ranking,
                  "expert_turn_steps": turn_steps, "policy_same_turn_signs": turn_agree,
                  "expert_world_yaw_steps": yaw_steps, "policy_same_yaw_sign": yaw_agree,
                  "expert_yaw_signs": dict(yaw_signs), "policy_yaw_signs": dict(policy_yaw_signs),
                  "deliberate_yaw_confusion": dict(sorted(deliberate.items()))}, indent=1))
