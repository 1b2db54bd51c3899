"""Records testbed episodes in the VPT contractor format (640x360 mp4 at 20 fps + jsonl).

As in VPT, the video carries no GUI cursor (the loader draws it from ``mouse.x/y``); line i holds
the action taken on frame i, the cursor and GUI state shown on frame i, and the cumulative stats
after that action, so an event's line is the step that caused it. The episode's ground truth
lists, for every registered task whose stat rose, the first such line. ``EpisodeRecorder`` records
any behaviour (an expert, a policy in the evaluation loop); ``record_episode`` is the expert's.
"""

from __future__ import annotations

from pathlib import Path

from prismatic_cab.data.tasks import TASKS as REGISTRY
from prismatic_cab.data.vpt.writer import ActionLogger, RecordingWriter
from prismatic_cab.sim.env import make_env
from prismatic_cab.sim.experts import make_expert


def stats_json(stats: dict) -> dict[str, int]:
    return {f"minecraft.{kind}:minecraft.{item}": n for kind, items in stats.items() for item, n in items.items() if n}


class EpisodeRecorder:
    """Call ``step(action)`` instead of ``env.step`` to record it; ``close()`` publishes, ``abort()`` drops.

    ``step(action, label=...)`` executes ``action`` but writes ``label`` as the line's action (DAgger: the frame is
    the state the executed actions led to, the line the expert's action for it); stats and events stay those of
    the executed episode. The logger's key/button/hotbar bookkeeping follows the written stream, so a loader decodes
    exactly the labels."""

    def __init__(self, env, out_dir: str | Path, name: str) -> None:
        self.env, self.name = env, name
        self.writer, self.logger = RecordingWriter(out_dir, name), ActionLogger()
        self.frame = env.render_frame(cursor=False)
        self.first_seen: dict[str, int] = {}
        self.start = stats_json(env.stats)

    def step(self, action: dict, label: dict | None = None):
        env, t = self.env, self.env.t
        gui_open, cursor = env.gui is not None, tuple(env.gui.cursor) if env.gui else (640.0, 360.0)
        p = env.player
        obs, reward, terminated, truncated, info = env.step(action)
        self.writer.add_frame(self.frame)
        now = stats_json(env.stats)
        for key, value in now.items():
            if key not in self.first_seen and value > self.start.get(key, 0):
                self.first_seen[key] = t
        self.writer.add_line({**self.logger.fields(action if label is None else label, cursor), "isGuiOpen": gui_open,
                              "isGuiInventory": gui_open and env.gui is not None and env.gui.screen == "inventory",
                              "yaw": p.yaw, "pitch": p.pitch, "xpos": p.x, "ypos": 64.0, "zpos": p.z, "tick": t,
                              "milli": 50 * t, "serverTick": t, "serverTickDurationMs": 1.0,
                              "inventory": [{"type": k, "quantity": v} for k, v in sorted(info["inventory"].items())],
                              "health": info["health"], "stats": now})
        self.frame = env.render_frame(cursor=False) if env.draw_cursor else obs["image"]
        return obs, reward, terminated, truncated, info

    def events(self) -> list[list]:
        """[recording, task id, first line] for every registered task whose stat rose."""
        found = [[self.name, t.task_id, self.first_seen[t.stat_key]] for t in REGISTRY.values()
                 if t.stat_key in self.first_seen]
        return sorted(found, key=lambda e: e[1])

    def close(self) -> None:
        self.writer.close()

    def abort(self) -> None:
        self.writer.abort()


def record_episode(task: str, seed: int, out_dir: str | Path, name: str, max_steps: int = 600,
                   full_horizon: bool = False, view: str = "privileged") -> dict:
    """One noiseless expert episode; it stops once the expert is done unless ``full_horizon`` (then it runs all
    ``max_steps``, the expert idling after success as in an evaluation bank's episodes). ``view``: the expert's
    (``sim.experts.base``)."""
    env = make_env(task, seed=seed, render_size=(640, 360), max_steps=max_steps, draw_cursor=False)
    expert = make_expert(env, view=view)
    recorder = EpisodeRecorder(env, out_dir, name)
    try:
        for _ in range(max_steps):
            _, _, terminated, truncated, _ = recorder.step(expert())
            if (expert.done and not full_horizon) or terminated or truncated:
                break
    except BaseException:
        recorder.abort()
        raise
    recorder.close()
    return {"recording": name, "task": task, "success": env.success_t[0] is not None, "t_star": env.success_t[0],
            "events": recorder.events(), "steps": recorder.writer.num_lines}
