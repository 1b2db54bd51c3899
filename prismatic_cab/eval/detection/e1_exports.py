"""E1 from exports: score the dev and test banks with every export, in memory, after every check passed.

The score records are the hand-off to the numpy-only E1 (``e1``): one per (method, episode), so
exports of this stack and detectors trained elsewhere are calibrated and evaluated by the same
code; the caller writes them (``scores_{dev,test}.jsonl``) only once E1 has succeeded. A BPT export
contributes one method per readout (``NAME/full`` ... ``NAME/learnable``); the learnable readout is
fit on the dev bank's posteriors only and frozen before the test bank is scored, and its weights
travel into ``calibration.json`` with the rule.

Checks before the first policy call (issue 20, case 3: a refused rerun had already rescored both
banks and rewritten the folder's score files): the readouts and names, both banks (``Bank.load``
checks their seals), every export (``EvalPolicy.load`` checks its hashes) and, against a frozen
calibration, every method's rule (head, K, readout, the weights it was calibrated on, a learnable
readout's saved weights) and the test bank's episodes against the calibration's dev episodes;
without one, a dev bank sharing an episode with the test bank. Each export is loaded once for the
checks and once more to score (one policy in memory at a time, as before); a manifest that changes
in between is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

from prismatic_cab.eval.core.calibration_file import CalibrationFile
from prismatic_cab.eval.core.learnable_readout import LearnableReadout
from prismatic_cab.eval.core.learnable_readout import fit as fit_learnable
from prismatic_cab.eval.core.scores_io import ScoreRecord
from prismatic_cab.eval.core.switching import BPT_READOUTS
from prismatic_cab.eval.detection.bank import Bank
from prismatic_cab.eval.detection.scoring import score_bank
from prismatic_cab.eval.exported.policy import EvalPolicy


@dataclass
class ExportScores:
    """What ``score_exports`` returns: the records of both banks, each method's identity, the measured speeds."""

    dev_records: list[ScoreRecord] | None   # None without a dev bank (a test run against a frozen calibration)
    test_records: list[ScoreRecord]
    methods: dict[str, dict]                # E1's ``method_info``: head, K, readout, kernel, export, weights_sha256...
    speeds: dict


def _records(method: str, outputs, policy: EvalPolicy, readout: str, learnable) -> list[ScoreRecord]:
    return [ScoreRecord(method, o.episode.recording, o.episode.task, o.episode.t_star,
                        o.scores(policy, readout, learnable)) for o in outputs]


def _methods(policy: EvalPolicy, readouts: tuple[str, ...]) -> dict[str, tuple[str, dict]]:
    """Per table row of this export: the readout it is scored with and its identity (learnable still None)."""
    out = {}
    for readout in (readouts if policy.is_bpt else ("full",)):   # a baseline has its head's score only
        out[policy.method_names((readout,))[0]] = (readout, {
            "head": policy.head, "K": policy.bpt_window, "readout": readout if policy.is_bpt else None,
            "kernel": policy.score_kind(readout), "how_on": policy.how_on, "export": str(policy.export_dir),
            "weights_sha256": policy.weights_sha256, "learnable": None})
    return out


def _check_frozen(frozen: CalibrationFile, methods: dict[str, tuple[str, dict]], test: Bank, test_bank: str) -> dict:
    """Every method's frozen rule checked for this export; the learnable readouts it saved, by method."""
    learnable = {}
    for method, (_, info) in methods.items():
        frozen.rule_for(method, info["head"], info["K"], info["readout"],
                        weights=(info["weights_sha256"], info["export"]))
        if info["readout"] == "learnable":
            learnable[method] = LearnableReadout.from_json(frozen.entry(method).learnable,
                                                           f"{frozen.path}: methods.{method}.learnable")
    frozen.check_test_episodes([e.recording for e in test.episodes], f"the test bank {test_bank}")
    return learnable


def score_exports(exports: list[str], dev_bank: str | None, test_bank: str, *, names: list[str] | None = None,
                  readouts: tuple[str, ...] = ("full",), stride: int = 4, greedy: bool = False, seed: int = 0,
                  batch_size: int = 16, frozen: CalibrationFile | None = None, first_position: bool = False,
                  progress: bool = False) -> ExportScores:
    """Score both banks with every export (module docstring: everything is checked first; nothing is written).

    Without a dev bank (a test run against a ``frozen`` calibration) only the test bank is scored
    and a learnable readout is the one saved in the calibration file.
    """
    unknown = [r for r in readouts if r not in BPT_READOUTS]
    if unknown:
        raise ValueError(f"readouts: unknown {unknown}; expected a subset of {list(BPT_READOUTS)}")
    if names and len(names) != len(exports):
        raise ValueError(f"names: {len(names)} names for {len(exports)} exports")
    dev, test = (Bank.load(dev_bank) if dev_bank else None), Bank.load(test_bank)
    if dev is not None:
        shared = sorted({e.recording for e in dev.episodes} & {e.recording for e in test.episodes})
        if shared:
            raise ValueError(f"the dev bank {dev_bank} and the test bank {test_bank} share episode {shared[0]!r} "
                             f"({len(shared)} in all); calibration must not see test episodes: build them with "
                             f"--split dev and --split test")
    identities, seen, frozen_learnable = [], {}, {}
    for i, export in enumerate(exports):   # the checks, before any policy call
        policy = EvalPolicy.load(export, names[i] if names else None)
        if policy.name in seen:
            raise ValueError(f"exports: {seen[policy.name]} and {export} are both named {policy.name!r}; pass --names")
        seen[policy.name] = export
        methods = _methods(policy, readouts)
        if frozen is not None:
            frozen_learnable.update(_check_frozen(frozen, methods, test, test_bank))
        identities.append((policy.name, policy.weights_sha256))
        del policy   # one policy in memory at a time
    dev_records, test_records, methods, speeds = [], [], {}, {}
    kw = {"stride": stride, "greedy": greedy, "seed": seed, "batch_size": batch_size, "progress": progress,
          "first_position": first_position}
    for export, (name, weights) in zip(exports, identities):
        policy = EvalPolicy.load(export, name)
        if policy.weights_sha256 != weights:
            raise ValueError(f"{export}/manifest.json changed while this run started (sha256 {weights[:12]}... "
                             f"then {policy.weights_sha256[:12]}...)")
        dev_out = []
        if dev is not None:
            dev_out, speeds[f"{policy.name}|dev"] = score_bank(policy, dev, **kw)
        test_out, speeds[f"{policy.name}|test"] = score_bank(policy, test, **kw)
        for method, (readout, info) in _methods(policy, readouts).items():
            learnable = None
            if readout == "learnable":
                learnable = frozen_learnable[method] if frozen is not None else fit_learnable(
                    [o.posteriors for o in dev_out], [o.episode.t_star for o in dev_out], seed=seed)
            dev_records += _records(method, dev_out, policy, readout, learnable)
            test_records += _records(method, test_out, policy, readout, learnable)
            methods[method] = {**info, "learnable": learnable.to_json() if learnable is not None else None}
    return ExportScores(dev_records if dev is not None else None, test_records, methods, speeds)
