"""E1 from exports: score the dev and test banks with every export and write the two score files.

The score files are the hand-off to the numpy-only E1 (``e1``): one line per (method, episode),
so exports of this stack and detectors trained elsewhere are calibrated and evaluated by the same
code. A BPT export contributes one method per readout (``NAME/full`` ... ``NAME/learnable``); the
learnable readout is fit on the dev bank's posteriors only and frozen before the test bank is
scored, and its weights travel into ``calibration.json`` with the rule.
"""

from __future__ import annotations

from pathlib import Path

from prismatic_cab.eval.bank import Bank
from prismatic_cab.eval.calibration import CalibrationFile
from prismatic_cab.eval.learnable_readout import LearnableReadout
from prismatic_cab.eval.learnable_readout import fit as fit_learnable
from prismatic_cab.eval.policy import BPT_READOUTS, EvalPolicy
from prismatic_cab.eval.scores_io import ScoreRecord, write_scores
from prismatic_cab.eval.scoring import score_bank


def _records(method: str, outputs, policy: EvalPolicy, readout: str, learnable) -> list[ScoreRecord]:
    return [ScoreRecord(method, o.episode.recording, o.episode.task, o.episode.t_star,
                        o.scores(policy, readout, learnable)) for o in outputs]


def score_exports(exports: list[str], dev_bank: str | None, test_bank: str, out: str | Path, *,
                  names: list[str] | None = None, readouts: tuple[str, ...] = ("full",), stride: int = 4,
                  greedy: bool = False, seed: int = 0, batch_size: int = 16, frozen: CalibrationFile | None = None,
                  first_position: bool = False, progress: bool = False) -> tuple[Path | None, Path, dict, dict]:
    """Writes ``out/scores_{dev,test}.jsonl``; returns their paths, each method's identity, and speeds.

    Without a dev bank (a test run against a ``frozen`` calibration) only the test bank is scored
    and a learnable readout is the one saved in the calibration file.
    """
    unknown = [r for r in readouts if r not in BPT_READOUTS]
    if unknown:
        raise ValueError(f"readouts: unknown {unknown}; expected a subset of {list(BPT_READOUTS)}")
    if names and len(names) != len(exports):
        raise ValueError(f"names: {len(names)} names for {len(exports)} exports")
    dev, test = (Bank.load(dev_bank) if dev_bank else None), Bank.load(test_bank)
    out = Path(out)
    dev_records, test_records, methods, speeds, seen = [], [], {}, {}, set()
    for i, export in enumerate(exports):
        policy = EvalPolicy.load(export, names[i] if names else None)
        if policy.name in seen:
            raise ValueError(f"exports: two exports are both named {policy.name!r}; pass --names")
        seen.add(policy.name)
        kw = {"stride": stride, "greedy": greedy, "seed": seed, "batch_size": batch_size, "progress": progress,
              "first_position": first_position}
        dev_out = []
        if dev is not None:
            dev_out, speeds[f"{policy.name}|dev"] = score_bank(policy, dev, **kw)
        test_out, speeds[f"{policy.name}|test"] = score_bank(policy, test, **kw)
        for readout in (readouts if policy.is_bpt else ("full",)):
            method = policy.method_names((readout,))[0]
            learnable = None
            if readout == "learnable" and frozen is not None:
                try:
                    entry = frozen.entry(method)
                except KeyError as err:  # one clear line, not a traceback
                    raise ValueError(err.args[0]) from None
                learnable = LearnableReadout.from_json(entry.learnable, f"{frozen.path}: methods.{method}.learnable")
            elif readout == "learnable":
                learnable = fit_learnable([o.posteriors for o in dev_out], [o.episode.t_star for o in dev_out],
                                          seed=seed)
            dev_records += _records(method, dev_out, policy, readout, learnable)
            test_records += _records(method, test_out, policy, readout, learnable)
            methods[method] = {"head": policy.head, "K": policy.bpt_window,
                               "readout": readout if policy.is_bpt else None, "kernel": policy.score_kind(readout),
                               "how_on": policy.how_on, "export": str(policy.export_dir),
                               "learnable": learnable.to_json() if learnable is not None else None}
    dev_path, test_path = (out / "scores_dev.jsonl" if dev is not None else None), out / "scores_test.jsonl"
    if dev_path is not None:
        write_scores(dev_path, dev_records)
    write_scores(test_path, test_records)
    return dev_path, test_path, methods, speeds
