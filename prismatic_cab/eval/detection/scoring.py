"""E1 score streams: a policy's per-step completion readouts on a bank's fixed trajectories.

One definition for E1 and E2 (``rollout`` runs the same schedule in closed loop): the policy is
queried every ``stride`` steps (default 4, the paper's inference stride) with the F frames ending
at that step; the chunk's ``stride`` completion readouts are the outputs for those steps. Inside
a chunk the suffix is conditioned on the actions actually executed -- on a bank, the recorded
ones, teacher-forced -- and, for How-ON, on a BPT token drawn from the posterior just read out.

Cost: the actions are known, so How-OFF and baseline exports need one teacher-forced forward per
query; How-ON needs one suffix pass per chunk step, because step j's BPT token is drawn from step
j's posterior before step j+1 is read -- over one KV-cached prefix (``CaBPolicy.cache_prefix``), so
frames and instruction are encoded once per query (not ``predict``'s token-by-token decode).
``stride=1`` gives one readout per step that depends on the frames and instruction only;
``first_position`` keeps the deployed stride but holds each chunk's position-0 readout (read at START,
from frames and instruction only, before any BPT token) over the chunk, so detection at position 0 is
measured on the same schedule at a fraction of the cost (How-ON decodes one position). The next
episodes are decoded in a background thread while the policy scores the current ones.

Sampling is batch-invariant: step t of an episode draws its BPT token by inverse CDF from a
uniform that depends only on (seed, recording, t), so a bank scores the same in any batch size or
order (``greedy`` takes the argmax instead, in E1 and E2 alike).
"""

from __future__ import annotations

import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from prismatic_cab.completion.sampling import inverse_cdf
from prismatic_cab.completion.targets import NO_EVENT
from prismatic_cab.data.frame_history import history_lines
from prismatic_cab.eval.detection.bank import Bank, BankEpisode, EpisodeData, read_episode
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.models.batch import PolicyBatch


@dataclass
class EpisodeOutputs:
    """Per-step completion outputs of one episode: BPT posteriors (T, |Y|) or baseline scores (T,)."""

    episode: BankEpisode
    posteriors: np.ndarray | None
    baseline_scores: np.ndarray | None

    def scores(self, policy: EvalPolicy, readout: str = "full", learnable=None) -> np.ndarray:
        """s_t of this episode for one readout (BPT) or the head's own score (baselines)."""
        if self.posteriors is None:
            return self.baseline_scores
        return policy.readout_scores(self.posteriors, readout, learnable)


def bpt_uniforms(seed: int, recording: str, length: int) -> np.ndarray:
    """The uniforms that draw an episode's BPT tokens (batch-invariant sampling)."""
    rng = np.random.default_rng([int(seed), zlib.crc32(recording.encode())])
    return rng.random(length)


def draw_from_posterior(probs: torch.Tensor, uniforms: torch.Tensor, greedy: bool) -> torch.Tensor:
    """(B, |Y|) posteriors -> (B,) ids: argmax, or the inverse CDF at ``uniforms`` (``completion.sampling``)."""
    return probs.argmax(-1) if greedy else inverse_cdf(probs, uniforms)


@dataclass
class _Query:
    row: int     # which episode of the batch list
    start: int   # first step of the chunk


def _query_batch(policy: EvalPolicy, data: list[EpisodeData], queries: list[_Query], stride: int,
                 text: tuple[torch.Tensor, torch.Tensor]) -> PolicyBatch:
    frames, buttons, mice, valid = [], [], [], []
    for q in queries:
        d = data[q.row]
        lines = history_lines(q.start, policy.num_frames, policy.frame_spacing)
        frames.append(d.frames[lines])
        steps = q.start + np.arange(stride)
        ok = steps < d.episode.length
        rows = np.minimum(steps, d.episode.length - 1)
        buttons.append(np.where(ok, d.button_ids[rows], 0))
        mice.append(np.where(ok, d.mouse_ids[rows], 0))
        valid.append(ok)
    ids, mask = text
    rows = torch.as_tensor([q.row for q in queries])
    device = policy.device
    as_t = lambda x: torch.as_tensor(np.stack(x)).to(device)  # noqa: E731
    n = len(queries)
    return PolicyBatch(frames=as_t(frames), text_ids=ids[rows.to(ids.device)], text_mask=mask[rows.to(mask.device)],
                       bpt_ids=torch.zeros(n, stride, dtype=torch.long, device=device),
                       button_ids=as_t(buttons), mouse_ids=as_t(mice),
                       event_offset=torch.full((n, stride), NO_EVENT, dtype=torch.long, device=device),
                       step_mask=as_t(valid), action_mask=as_t(valid))


@torch.no_grad()
def score_episodes(policy: EvalPolicy, data: list[EpisodeData], *, stride: int = 4, greedy: bool = False,
                   seed: int = 0, batch_size: int = 16, first_position: bool = False) -> list[EpisodeOutputs]:
    """Completion outputs of every step of every episode in ``data`` (batched across episodes)."""
    if stride < 1:
        raise ValueError(f"stride: expected an integer >= 1, got {stride}")
    model = policy.policy
    text = policy.encode_instructions([d.episode.instruction for d in data])
    queries = [_Query(r, s) for r, d in enumerate(data) for s in range(0, d.episode.length, stride)]
    outputs = [np.zeros((d.episode.length, model.completion_head.vocab.size) if policy.is_bpt
                        else d.episode.length, dtype=np.float64) for d in data]
    uniforms = [torch.as_tensor(bpt_uniforms(seed, d.episode.recording, d.episode.length)) for d in data]
    for lo in range(0, len(queries), batch_size):
        chunk = queries[lo: lo + batch_size]
        batch = _query_batch(policy, data, chunk, stride, text)
        if policy.is_bpt and policy.how_on:
            probs, cached = None, model.cache_prefix(*model.embed_prefix(batch.frames, batch.text_ids, batch.text_mask))
            for j in range(1 if first_position else stride):  # step j's token is drawn before step j+1 is read
                probs = model.completion_from_cache(cached, batch).float().softmax(-1)
                u = torch.stack([uniforms[q.row][min(q.start + j, data[q.row].episode.length - 1)] for q in chunk])
                batch.bpt_ids[:, j] = draw_from_posterior(probs[:, j], u.to(probs.device), greedy)
            result = probs
        else:
            completion = model(batch).completion
            result = completion.float().softmax(-1) if policy.is_bpt else model.completion_score(completion)
        if first_position:   # position 0's readout for every step of the chunk
            result = result[:, :1].expand_as(result)
        result = result.double().cpu().numpy()
        for i, q in enumerate(chunk):
            n = min(stride, data[q.row].episode.length - q.start)
            outputs[q.row][q.start: q.start + n] = result[i, :n]
    return [EpisodeOutputs(d.episode, out if policy.is_bpt else None, None if policy.is_bpt else out)
            for d, out in zip(data, outputs)]


def score_bank(policy: EvalPolicy, bank: Bank, *, stride: int = 4, greedy: bool = False, seed: int = 0,
               batch_size: int = 16, episodes_per_read: int = 8, first_position: bool = False,
               progress: bool = False) -> tuple[list, dict]:
    """Outputs for every bank episode, plus the measured speed (frames/s = scored steps per second)."""
    episodes, results = list(bank.episodes), []
    start, steps = time.perf_counter(), 0
    bar = tqdm(total=sum(e.length for e in episodes), desc=f"score {policy.name} on {bank.split}", unit="frame",
               disable=not progress)
    read = lambda group: [read_episode(bank, e, policy.preprocessing, policy.policy.action_tokenizer)  # noqa: E731
                          for e in group]
    groups = [episodes[lo: lo + episodes_per_read] for lo in range(0, len(episodes), episodes_per_read)]
    with ThreadPoolExecutor(max_workers=1) as pool:  # decode the next episodes while the policy scores these
        pending = pool.submit(read, groups[0]) if groups else None
        for i in range(len(groups)):
            data = pending.result()
            pending = pool.submit(read, groups[i + 1]) if i + 1 < len(groups) else None
            results += score_episodes(policy, data, stride=stride, greedy=greedy, seed=seed, batch_size=batch_size,
                                      first_position=first_position)
            done = sum(d.episode.length for d in data)
            steps += done
            bar.update(done)
    bar.close()
    seconds = time.perf_counter() - start
    speed = {"frames": steps, "seconds": round(seconds, 3), "frames_per_s": round(steps / max(seconds, 1e-9), 1)}
    return results, speed
