"""Closed-loop trace of a policy on craft:crafting_table beside the observable expert's own episode on the same seed:
per step, GUI open, cursor (recorder px), and the buttons pressed. usage: trace_craft.py EXPORT N_EPISODES HORIZON"""
import json
import sys

import torch

from prismatic_cab.eval.closed_loop.envs import TestbedEnv
from prismatic_cab.eval.closed_loop.rollout import EpisodeSpec, run_episodes
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.sim.experts import make_expert
from prismatic_cab.sim.seeds import episode_seed

torch.set_num_threads(2)
export, n, horizon = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
TASK = ("craft:crafting_table",)
traces = {}


def line(frame, action):
    keys = sorted(k for k, v in action.items() if k != "camera" and int(v))
    return [int(frame.gui_open), [round(float(c)) for c in frame.cursor_xy], keys,
            [round(float(c), 1) for c in action["camera"]]]


class Traced(TestbedEnv):
    __test__ = False

    def reset(self, seed):
        self._last = super().reset(seed)
        return self._last

    def step(self, action, label=None):
        traces.setdefault(self._name, []).append(line(self._last, action))
        self._last = super().step(action, label)
        return self._last


def make_env(spec):
    e = Traced(spec.tasks, max_steps=horizon)
    e._name = spec.key
    return e


pol = EvalPolicy.load(export)
specs = [EpisodeSpec(f"ep{i}", TASK, episode_seed("test", 0, i)) for i in range(n)]
results, _ = run_episodes(pol, specs, make_env, greedy_actions=True, batch_size=n)
experts = {}
for i in range(n):
    env = TestbedEnv(TASK, max_steps=horizon)
    frame = env.reset(episode_seed("test", 0, i))
    expert, steps = make_expert(env.env, seed=i, view="observable"), []
    for _ in range(horizon):
        action = expert()
        steps.append(line(frame, action))
        frame = env.step(action)
        if env.env.done if hasattr(env.env, "done") else False:
            break
    experts[f"ep{i}"] = steps
print(json.dumps({"export": export, "success": [r.success for r in results],
                  "policy": {k: v[:80] for k, v in traces.items()}, "expert": {k: v[:80] for k, v in experts.items()}}))
