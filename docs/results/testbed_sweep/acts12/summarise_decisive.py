"""One line per (row, task) from probe_decisive_steps.py's JSON files: the decisive presses' recall (expert presses
the policy matches) and false press rate, per place, the AUROC of its press probability (mean at the presses vs elsewhere), and the turn-sign agreement. usage: summarise_decisive.py FILE..."""
import json
import sys

for path in sys.argv[1:]:
    d = json.load(open(path))
    keys = {k: v for k, v in d["per_key"].items() if v["expert_presses"] >= 2 and not k.endswith((":jump", ":sprint"))}
    rank = d["press_probability"]
    cells = [f"{k} {v['policy_also']}/{v['expert_presses']} (false {v['false_press_rate']:.2f}, AUROC "
             f"{rank[k]['auroc']}, p {rank[k]['mean_prob_at_presses']:.2f} vs {rank[k]['mean_prob_elsewhere']})"
             for k, v in keys.items()]
    print(f"{d['export'].rsplit('/', 1)[-1]:6s} {d['task']:22s} steps {d['steps']:4d} gui {d['gui_steps']:4d} "
          f"turn {d['policy_same_turn_signs']}/{d['expert_turn_steps']} "
          f"yaw {d.get('policy_same_yaw_sign', '-')}/{d.get('expert_world_yaw_steps', '-')} | " + "; ".join(cells))
