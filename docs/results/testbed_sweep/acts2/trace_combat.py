"""Closed-loop trace of a policy on combat:cow: per step, the angle to the nearest cow (in view or not), and the
policy's yaw / forward / attack. usage: trace_combat.py EXPORT N_EPISODES HORIZON"""
import json, sys
import numpy as np, torch
from prismatic_cab.eval.closed_loop.envs import TestbedEnv
from prismatic_cab.eval.closed_loop.rollout import EpisodeSpec, run_episodes
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.sim.experts.base import IN_VIEW
from prismatic_cab.sim.seeds import episode_seed
from prismatic_cab.sim.world import angle_to

torch.set_num_threads(2)
export, n, horizon = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
traces = {}

class Traced(TestbedEnv):
    __test__ = False
    def step(self, action, label=None):
        p, env = self.env.player, self.env
        cows = [m for m in env.mobs if m.kind == "cow"]
        ang = min((angle_to(p.x, p.z, p.yaw, m.x, m.z) for m in cows), key=abs) if cows else None
        traces.setdefault(self._name, []).append(
            (None if ang is None else round(float(ang), 1), round(float(action["camera"][1]), 2),
             int(action.get("forward", 0)), int(action.get("attack", 0))))
        return super().step(action, label)

def make_env(spec):
    e = Traced(spec.tasks, max_steps=horizon); e._name = spec.key; return e

pol = EvalPolicy.load(export)
specs = [EpisodeSpec(f"ep{i}", ("combat:cow",), episode_seed("test", 0, i)) for i in range(n)]
results, _ = run_episodes(pol, specs, make_env, greedy_actions=True, batch_size=n)
out = {}
for name, tr in traces.items():
    a = np.array([t[0] if t[0] is not None else np.nan for t in tr]); yaw = np.array([t[1] for t in tr])
    seen = np.abs(a) <= IN_VIEW
    toward = np.sign(yaw[seen & (np.abs(a) > 5)]) == np.sign(a[seen & (np.abs(a) > 5)])
    out[name] = {"steps": len(tr), "cow_in_view_share": round(float(seen.mean()), 3),
                 "turns_toward_seen_cow_gt5deg": (round(float(toward.mean()), 3) if toward.size else None, int(toward.size)),
                 "mean_abs_angle_when_seen": round(float(np.abs(a[seen]).mean()), 1) if seen.any() else None,
                 "forward_share": round(float(np.mean([t[2] for t in tr])), 3),
                 "attack_share": round(float(np.mean([t[3] for t in tr])), 3),
                 "first_60": tr[:60:3]}
print(json.dumps({"export": export, "success": [r.success for r in results], "episodes": out}, indent=1))
