"""The small environment protocol closed-loop evaluation runs on, and its embedded-testbed implementation.

What E2 needs of an environment, and nothing more: ``reset(seed)`` and ``step(action)`` returning
a ``Frame`` (the 640x360 RGB picture without a drawn cursor, whether a GUI is open and where the
cursor is, so the one preprocessing path can draw it as training saw it), the active
sub-instruction set by the caller (``set_active``), per-subtask first-success steps tracked
independently of which one is active, and death without termination. ``MineStudioEnv``
(``minestudio_env``) implements the same protocol on MineStudio's ``MinecraftSim``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from prismatic_cab.data.tasks import get_task

#: T_max of the paper: single tasks 600 steps, composites 1800
SINGLE_HORIZON, COMPOSITE_HORIZON = 600, 1800


def horizon_for(tasks: tuple[str, ...]) -> int:
    return SINGLE_HORIZON if len(tasks) == 1 else COMPOSITE_HORIZON


@dataclass
class Frame:
    rgb: np.ndarray                 # (360, 640, 3) uint8, no cursor drawn
    gui_open: bool
    cursor_xy: tuple[float, float]  # recorder screen pixels (1280x720)


class EvalEnv(Protocol):
    tasks: tuple[str, ...]
    max_steps: int

    def reset(self, seed: int) -> Frame: ...
    def step(self, action: dict) -> Frame: ...
    def set_active(self, index: int) -> None: ...

    @property
    def active(self) -> int: ...

    @property
    def first_success(self) -> list[int | None]: ...


def instruction_of(task: str) -> str:
    """The canonical instruction text of a task (its first paraphrase; training samples all of them)."""
    return get_task(task).instructions[0]


class TestbedEnv:
    """``EvalEnv`` over the embedded Minecraft-like testbed (``prismatic_cab.sim``)."""

    __test__ = False  # not a pytest test class, whatever its name

    def __init__(self, tasks: tuple[str, ...], max_steps: int | None = None) -> None:
        self.tasks = tuple(tasks)
        self.max_steps = max_steps or horizon_for(self.tasks)
        self.env = None
        self.recorder = None
        self._record: tuple | None = None

    def record_to(self, out_dir, name: str) -> None:
        """Record the episode that the next ``reset`` starts (VPT format), published by ``close``."""
        self._record = (out_dir, name)

    def reset(self, seed: int) -> Frame:
        from prismatic_cab.sim.env import make_env

        task = self.tasks[0] if len(self.tasks) == 1 else list(self.tasks)
        self.env = make_env(task, seed=int(seed), render_size=(640, 360), max_steps=self.max_steps,
                            draw_cursor=False)
        if self._record is not None:
            from prismatic_cab.sim.recorder import EpisodeRecorder

            self.recorder, self._record = EpisodeRecorder(self.env, *self._record), None
        return self._frame(self.env.render_frame(cursor=False))

    def step(self, action: dict, label: dict | None = None) -> Frame:
        """Execute ``action``; a recording writes ``label`` in its place when given (``sim.recorder``)."""
        if label is not None and self.recorder is None:
            raise ValueError("TestbedEnv.step: a label is only written to a recording (record_to before reset)")
        obs, _, _, _, _ = (self.env.step(action) if self.recorder is None else self.recorder.step(action, label))
        return self._frame(obs["image"])

    def close(self, keep: bool = True) -> None:
        """Publish (or, with ``keep=False``, drop) the recording of the episode, if one was asked for."""
        if self.recorder is not None:
            self.recorder.close() if keep else self.recorder.abort()
            self.recorder = None

    def set_active(self, index: int) -> None:
        self.env.set_active(index)

    @property
    def active(self) -> int:
        return int(self.env.active)

    @property
    def first_success(self) -> list[int | None]:
        return list(self.env.success_t)

    def _frame(self, rgb: np.ndarray) -> Frame:
        gui = self.env.gui
        return Frame(rgb, gui is not None, tuple(gui.cursor) if gui is not None else (640.0, 360.0))
