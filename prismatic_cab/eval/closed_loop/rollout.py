"""Closed loop: many environments stepped together with one batched policy call per query, and a switch rule.

The schedule is ``scoring``'s: a query every ``stride`` steps with the F frames ending there; the
chunk's actions are executed open-loop and its completion readouts are the scores of those
steps. Switching (the active sub-instruction):

- ``off``: never (single tasks; banks are rolled out with switching OFF);
- ``fs`` (fixed schedule): the horizon split uniformly, sub-instruction k starts at step
  floor(k * T_max / n);
- ``cd`` (completion-driven): the calibrated CaB-When wrapper (``switching.Switcher``) reads the
  score of every step. A trigger inside an open-loop chunk switches at once: the rest of the chunk
  is dropped and the policy is queried again at that step with the new instruction (the score of
  that new readout belongs to the switch step, which the restarted window does not count).

A switch also happens under ``fs`` mid-chunk the same way. Actions are sampled from the policy
(temperature 1) with one seeded generator per batch of episodes, or taken greedily (``greedy``: every token;
``greedy_actions``: the actions only, a How-ON BPT token still sampled); episodes run
in fixed groups of ``batch_size`` in the order given, so a rerun of the same group is identical.

Scripted control (``make_actor``): another actor (the testbed's scripted expert, which follows the
active sub-instruction) chooses every action and the policy only supplies the completion scores,
so the switching rule is judged apart from the policy's control. The policy is queried for an
episode only while something reads its scores: under ``fs``/``off`` never, under ``cd`` until the
last switch (the wrapper is one-shot and capped). ``stop_on_success`` ends an episode once every
sub-task has succeeded and the last one is active: nothing after that can change its E2 outcome
(banks keep the full horizon); ``stop_on_first_success`` ends it once sub-task 1 has succeeded (the
switching-OFF references that give E2 its offline t*).

Expert labels (DAgger, ``make_labeller``): a second actor is asked at every step what it would do; a recording
writes that label as the step's action while the executed action stays the policy's -- or, with probability
``expert_share`` per step (a generator seeded by the episode seed), the label itself is executed (DAgger's
beta-mixture). So the recorded frames are the states the policy visits and the lines the expert's answers.

``drop_unpublished_recordings``: when a run stops with episodes still recording (a refusal, a full
disk), their recordings are dropped -- without failing a second time (on a full disk the writer's
own close fails too) and without leaving the writer's temporary files.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm import tqdm

from prismatic_cab.eval.closed_loop.envs import EvalEnv, Frame, TestbedEnv, instruction_of
from prismatic_cab.eval.core.switching import Switcher, SwitchRule
from prismatic_cab.eval.exported.policy import EvalPolicy

SWITCHING_MODES = ("off", "fs", "cd")


@dataclass(frozen=True)
class EpisodeSpec:
    key: str                     # unique name of the episode (resume + results)
    tasks: tuple[str, ...]
    seed: int


@dataclass
class EpisodeResult:
    spec: EpisodeSpec
    first_success: list[int | None]
    switch_steps: list[int]
    scores: list[float]
    length: int
    extra: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return all(t is not None for t in self.first_success)

    @property
    def switch_step(self) -> int | None:
        return self.switch_steps[0] if self.switch_steps else None


class _Running:
    """One environment's state between steps."""

    def __init__(self, spec: EpisodeSpec, env: EvalEnv, policy: EvalPolicy, frame: Frame, switching: str,
                 rule: SwitchRule | None, actor: Callable[[], dict] | None,
                 labeller: Callable[[], dict] | None = None) -> None:
        self.spec, self.env, self.policy, self.actor, self.labeller = spec, env, policy, actor, labeller
        self.mix = np.random.default_rng([int(spec.seed), 0xDA66E4])   # DAgger's per-step expert/policy draw
        self.expert_steps = 0
        self.finished = False
        self.history = [self._prep(frame)]
        self.pending: list[tuple[dict, float]] = []
        self.action: dict = {}
        self.scores: list[float] = []
        self.switch_steps: list[int] = []
        # a single task still gets a two-state switcher, so its first Complete(t) is recorded (its "done" signal)
        self.switcher = Switcher(rule, max(2, len(spec.tasks))) if switching == "cd" else None
        n = len(spec.tasks)
        self.fs_steps = {env.max_steps * k // n for k in range(1, n)} if switching == "fs" else set()

    def _prep(self, frame: Frame) -> np.ndarray:
        return self.policy.preprocessing.from_render(frame.rgb, frame.gui_open, frame.cursor_xy)

    def reads_scores(self) -> bool:
        """Does anything still read this episode's scores? Its policy acts (learned control), or its CD
        wrapper can still switch (scripted control). Once False it stays False."""
        if self.actor is None:
            return True
        if self.switcher is None:
            return False
        last = len(self.spec.tasks) - 1
        return self.env.active < last or (last == 0 and not self.switch_steps)

    @property
    def instruction(self) -> str:
        return instruction_of(self.spec.tasks[self.env.active])

    def observe(self, frame: Frame) -> None:
        self.history.append(self._prep(frame))
        if len(self.history) > self.policy.history_span:
            self.history.pop(0)


def _chunk_scores(policy: EvalPolicy, prediction, readout: str, learnable) -> np.ndarray:
    if not policy.is_bpt:
        return prediction.completion_score.double().cpu().numpy()
    return policy.readout_scores(prediction.completion.double().cpu().numpy(), readout, learnable)


def _query(policy: EvalPolicy, running: list[_Running], schedule: _Schedule, generator) -> None:
    stride, readout, learnable = schedule.stride, schedule.readout, schedule.learnable
    frames = torch.as_tensor(np.stack([policy.stack_frames(r.history) for r in running])).to(policy.device)
    ids, mask = policy.encode_instructions([r.instruction for r in running])
    pred = policy.policy.predict(frames, ids, mask, chunk_len=stride, greedy=schedule.greedy,
                                 greedy_actions=schedule.greedy_actions, generator=generator)
    scores = _chunk_scores(policy, pred, readout, learnable)
    buttons, mice = pred.button_ids.cpu().numpy(), pred.mouse_ids.cpu().numpy()
    decode = policy.policy.action_tokenizer.decode
    for i, r in enumerate(running):
        r.pending = [(decode(int(buttons[i, j]), int(mice[i, j])), float(scores[i, j])) for j in range(stride)]


def drop_unpublished_recordings(envs: Iterable[EvalEnv]) -> None:
    """Drop the recording of every testbed env that has one open: best effort, and its temporary files go."""
    for env in list(envs):
        if not isinstance(env, TestbedEnv) or env.recorder is None:
            continue
        writer = env.recorder.writer
        try:
            env.close(keep=False)
        except OSError:   # a full disk fails the writer's abort too (its container and log flush on close)
            env.recorder = None
        for tmp in (writer._tmp_mp4, writer._tmp_jsonl):   # the writer's temporary names (data/vpt/writer.py)
            tmp.unlink(missing_ok=True)


@dataclass(frozen=True)
class _Schedule:
    """How a group of episodes is run: the switch mode and rule, the query schedule and the stop rules."""

    switching: str
    rule: SwitchRule | None
    stride: int
    greedy: bool             # argmax of every token (BPT and actions)
    greedy_actions: bool     # argmax of the action tokens only (a How-ON BPT token is still sampled)
    readout: str
    learnable: object
    stop_on_success: bool
    stop_on_first_success: bool
    expert_share: float = 0.0


def _check_switching(switching: str, rule: SwitchRule | None) -> None:
    if switching not in SWITCHING_MODES:
        raise ValueError(f"switching: expected one of {list(SWITCHING_MODES)}, got {switching!r}")
    if switching == "cd" and rule is None:
        raise ValueError("switching 'cd' needs a calibrated rule (calibration.json)")


def _start_group(policy: EvalPolicy, group: list[EpisodeSpec], make_env, make_actor,
                 schedule: _Schedule, make_labeller=None) -> list[_Running]:
    """Reset one environment per spec (in order) and wrap each in its running state."""
    running = []
    for spec in group:
        env = make_env(spec)
        frame = env.reset(spec.seed)
        actor = make_actor(spec, env) if make_actor is not None else None
        labeller = make_labeller(spec, env) if make_labeller is not None else None
        running.append(_Running(spec, env, policy, frame, schedule.switching, schedule.rule, actor, labeller))
    return running


def _fill_empty_chunks(live: list[_Running], stride: int, ask: Callable[[list[_Running]], None]) -> None:
    """Query the policy for every live episode whose chunk ran out and whose scores someone reads; the others
    get a chunk of no-op actions and no scores."""
    need = [r for r in live if not r.pending]
    asked = [r for r in need if r.reads_scores()]
    if asked:
        ask(asked)
    for r in need:
        if not r.reads_scores():   # scripted control, no switch left to decide: the policy is not asked
            r.pending = [({}, None)] * stride


def _take_outputs(live: list[_Running], t: int) -> list[_Running]:
    """Each live episode takes step t's action and score from its chunk; returns those that switch at t."""
    switched = []
    for r in live:
        r.action, score = r.pending.pop(0)
        r.scores.append(float("nan") if score is None else score)
        if r.switcher is not None:
            fire = score is not None and r.switcher.update(score)
        else:
            fire = t in r.fs_steps
        if fire and r.env.active < len(r.spec.tasks) - 1:
            r.env.set_active(r.env.active + 1)
            r.switch_steps.append(t)
            switched.append(r)
        elif fire and len(r.spec.tasks) == 1 and not r.switch_steps:
            r.switch_steps.append(t)  # single task: the first Complete(t) is its "done" signal
    return switched


def _requery_switched(switched: list[_Running], ask: Callable[[list[_Running]], None]) -> None:
    """Re-query at once with the new instruction (its first readout is the switch step's); drop the rest of
    the chunk of a switched episode whose scores nobody reads any more."""
    again = [r for r in switched if r.reads_scores()]
    if again:
        ask(again)
        for r in again:
            r.action, _ = r.pending.pop(0)
    for r in switched:
        if not r.reads_scores():
            r.pending = []


def _step_envs(live: list[_Running], schedule: _Schedule) -> None:
    """Execute each live episode's action (its actor's under scripted control) and apply the stop rules."""
    for r in live:
        action = r.actor() if r.actor is not None else r.action
        if r.labeller is None:
            frame = r.env.step(action)
        else:   # DAgger: the expert's label is written; executed with probability expert_share
            label = r.labeller()
            if r.mix.random() < schedule.expert_share:
                action, r.expert_steps = label, r.expert_steps + 1
            frame = r.env.step(action, label)
        if r.reads_scores():   # preprocessing (a JPEG round trip per frame) only for a policy to read
            r.observe(frame)
        r.finished = (schedule.stop_on_success and r.env.active == len(r.spec.tasks) - 1
                      and all(s is not None for s in r.env.first_success)) \
            or (schedule.stop_on_first_success and r.env.first_success[0] is not None)


def _run_group(policy: EvalPolicy, running: list[_Running], generator, schedule: _Schedule) -> int:
    """Step one group of episodes to its horizon (or until every episode finished); returns its env steps."""
    ask = lambda rs: _query(policy, rs, schedule, generator)  # noqa: E731
    env_steps = 0
    for t in range(max(r.env.max_steps for r in running)):
        live = [r for r in running if t < r.env.max_steps and not r.finished]
        if not live:
            break
        _fill_empty_chunks(live, schedule.stride, ask)
        switched = _take_outputs(live, t)
        _requery_switched(switched, ask)
        _step_envs(live, schedule)
        env_steps += len(live)
    return env_steps


@torch.no_grad()
def run_episodes(policy: EvalPolicy, specs: list[EpisodeSpec], make_env: Callable[[EpisodeSpec], EvalEnv], *,
                 switching: str = "off", rule: SwitchRule | None = None, stride: int = 4, greedy: bool = False,
                 greedy_actions: bool = False, seed: int = 0, batch_size: int = 8, learnable=None,
                 on_done: Callable[[EpisodeResult, EvalEnv], None] | None = None,
                 make_actor: Callable[[EpisodeSpec, EvalEnv], Callable[[], dict]] | None = None,
                 make_labeller: Callable[[EpisodeSpec, EvalEnv], Callable[[], dict]] | None = None,
                 expert_share: float = 0.0,
                 stop_on_success: bool = False, stop_on_first_success: bool = False,
                 progress: bool = False) -> tuple[list[EpisodeResult], dict]:
    """Roll every spec out to its horizon (or, with ``stop_on_success``, until every sub-task succeeded);
    ``on_done`` sees each result as soon as its group ends. ``make_actor(spec, env)`` (called after the
    reset) gives scripted control: its actions are executed, the policy only scores. ``make_labeller(spec, env)``
    gives expert labels (DAgger, module docstring): written to the env's recording, executed with probability
    ``expert_share``; ``EpisodeResult.extra["expert_steps"]`` counts the steps that executed the label."""
    _check_switching(switching, rule)
    if not 0.0 <= expert_share <= 1.0 or (expert_share > 0.0 and make_labeller is None):
        raise ValueError(f"expert_share: expected a share in [0, 1] with make_labeller given, got {expert_share!r}")
    if make_labeller is not None and make_actor is not None:
        raise ValueError("make_labeller: expert labels are for learned control (make_actor given)")
    schedule = _Schedule(switching, rule, stride, greedy, greedy_actions, rule.kernel if rule is not None else "full",
                         learnable, stop_on_success, stop_on_first_success, float(expert_share))
    results, env_steps, start = [], 0, time.perf_counter()
    bar = tqdm(total=len(specs), desc=f"e2 {policy.name} {switching}", unit="ep", disable=not progress)
    for lo in range(0, len(specs), batch_size):
        group = specs[lo: lo + batch_size]
        generator = torch.Generator(device=policy.device).manual_seed(int(seed) * 1_000_003 + group[0].seed)
        running = _start_group(policy, group, make_env, make_actor, schedule, make_labeller)
        env_steps += _run_group(policy, running, generator, schedule)
        for r in running:
            extra = {"expert_steps": r.expert_steps} if r.labeller is not None else {}
            result = EpisodeResult(r.spec, r.env.first_success, r.switch_steps, r.scores, len(r.scores), extra)
            results.append(result)
            if on_done is not None:
                on_done(result, r.env)
            bar.update(1)
    bar.close()
    seconds = time.perf_counter() - start
    return results, {"env_steps": env_steps, "seconds": round(seconds, 3),
                     "env_steps_per_s": round(env_steps / max(seconds, 1e-9), 1)}
