"""The policy queried on the observable expert's own closed-loop states (the expert acts; at every step the policy's
greedy first action is read from the same preprocessed frame): would the policy curve toward the slot and click where
the expert does? usage: probe_expert_states.py EXPORT TASK N_EPISODES STEPS"""
import json
import sys

import numpy as np
import torch

from prismatic_cab.eval.closed_loop.envs import TestbedEnv, instruction_of
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.sim.experts import make_expert
from prismatic_cab.sim.seeds import episode_seed


torch.set_num_threads(2)
export, task, n, steps = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
pol = EvalPolicy.load(export)
decode = pol.policy.action_tokenizer.decode


def keys(action):
    return sorted(k for k, v in action.items() if k != "camera" and int(v))


out = {}
for i in range(n):
    env = TestbedEnv((task,), max_steps=steps)
    frame = env.reset(episode_seed("test", 0, i))
    expert, history, rows = make_expert(env.env, seed=i, view="observable"), [], []
    ids, mask = pol.encode_instructions([instruction_of(task)])
    for t in range(steps):
        history = (history + [pol.preprocessing.from_render(frame.rgb, frame.gui_open, frame.cursor_xy)])[-pol.num_frames:]
        frames = torch.as_tensor(np.stack([pol.stack_frames(history)]))
        pred = pol.policy.predict(frames, ids, mask, chunk_len=1, greedy=False, greedy_actions=True,
                                  generator=torch.Generator().manual_seed(t))
        mine = decode(int(pred.button_ids[0, 0]), int(pred.mouse_ids[0, 0]))
        action = expert()
        rows.append({"t": t, "gui": int(frame.gui_open), "cursor": [round(float(c)) for c in frame.cursor_xy],
                     "expert": [keys(action), [round(float(c), 1) for c in action["camera"]]],
                     "policy": [keys(mine), [round(float(c), 1) for c in mine["camera"]]]})
        frame = env.step(action)
    out[f"ep{i}"] = rows
gui = [r for rows in out.values() for r in rows if r["gui"]]
clicks = [r for r in gui if "attack" in r["expert"][0]]
print(json.dumps({"export": export, "task": task, "gui_steps": len(gui),
                  "policy_camera_modes_on_gui_steps": sorted({tuple(r["policy"][1]) for r in gui}),
                  "expert_click_steps": len(clicks),
                  "policy_clicks_there": sum("attack" in r["policy"][0] for r in clicks),
                  "policy_clicks_on_any_gui_step": sum("attack" in r["policy"][0] for r in gui),
                  "episodes": out}))
