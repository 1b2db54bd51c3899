"""What ``vla_scripts/evaluate.py`` runs: the three modes wired from their modules, with files written safely.

- ``e1``: score files (any detector) or banks + exports -> ``calibration.json`` (dev only; or a
  frozen one given with ``--calibration``), ``results.json``, ``table.md``, ``scores_*.jsonl``; every
  check runs before the first policy call and the files are written only once E1 succeeded
  (``calibration.json`` last), so a refused run leaves the folder as it was.
- ``e2``: exports in closed loop on the testbed, FS and/or CD -> ``episodes.jsonl`` (resumable),
  ``results.json``, ``table.md``, ``videos/``.
- ``audit``: one export on one bank -> a PNG per episode, ``audit.jsonl``, ``reliability.png`` +
  ``reliability.json``.
Every finished run also writes ``evaluate_config_<mode>.json`` (the whole config; a refused run leaves the
one of the last run that finished); runs that query a policy write ``speed.json`` (measured frames/s or
env-steps/s). The folder is held (``util.folder_lock``) for the whole run: a second writer is refused.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from prismatic_cab.eval.app.config import EvaluateConfig
from prismatic_cab.util.folder_lock import hold_output_folder
from prismatic_cab.util.io import atomic_write_json, atomic_write_text


def run_evaluation(cfg: EvaluateConfig) -> dict:
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.num_threads:
        import torch

        torch.set_num_threads(cfg.num_threads)  # small models: per-op thread sync costs more than it saves
    progress = sys.stderr.isatty()
    with hold_output_folder(out):   # one writer per results folder (a second is refused naming the holder)
        if cfg.mode == "e1":
            summary = _e1(cfg, out, progress)
        elif cfg.mode == "e2":
            summary = _e2(cfg, out, progress)
        else:
            summary = _audit(cfg, out, progress)
        # the config beside the results it produced, written once the run's checks passed and its results exist
        atomic_write_json(out / f"evaluate_config_{cfg.mode}.json", dataclasses.asdict(cfg))
    return summary


def _e1(cfg: EvaluateConfig, out: Path, progress: bool) -> dict:
    """Every check first (frozen file or --recalibrate, criterion, rules, episodes, weights), then scoring and
    E1 in memory, and only then the folder's files (``calibration.json`` last): a refused run writes nothing."""
    from prismatic_cab.eval.core.calibration_file import CalibrationFile
    from prismatic_cab.eval.core.e1 import calibrate_and_evaluate, check_calibration_free, evaluate_e1, write_e1
    from prismatic_cab.eval.core.results import as_results
    from prismatic_cab.eval.core.scores_io import write_scores

    frozen = CalibrationFile.load(cfg.calibration) if cfg.calibration else None
    if frozen is not None:
        frozen.check_criterion(cfg.calibrate_by)  # before any scoring: a refused run writes nothing
    else:
        try:
            check_calibration_free(out, cfg.recalibrate)
        except FileExistsError as err:
            raise ValueError(f"{err} (or --recalibrate true)") from None
    method_info, speeds, scored = None, {}, None
    if cfg.exports:
        from prismatic_cab.eval.detection.e1_exports import score_exports

        scored = score_exports(cfg.exports, cfg.dev_bank or None, cfg.test_bank, names=cfg.names or None,
                               readouts=tuple(cfg.readouts), stride=cfg.stride, greedy=cfg.greedy, seed=cfg.seed,
                               batch_size=cfg.batch_size, frozen=frozen, first_position=cfg.first_position,
                               progress=progress)
        dev_scores, test_scores, method_info, speeds = scored.dev_records, scored.test_records, scored.methods, \
            scored.speeds
        dev_source = cfg.dev_bank or None
    else:
        dev_scores, test_scores, dev_source = cfg.dev_scores or None, cfg.test_scores, cfg.dev_scores or None
    calibration = None
    if frozen is not None:
        results = evaluate_e1(test_scores, frozen, None, bootstrap=cfg.bootstrap, seed=cfg.seed,
                              method_info=method_info, calibrate_by=cfg.calibrate_by)
    else:
        calibration, results = calibrate_and_evaluate(dev_scores, test_scores, out, bootstrap=cfg.bootstrap,
                                                      seed=cfg.seed, L_grid=cfg.L_grid, method_info=method_info,
                                                      calibrate_by=cfg.calibrate_by, dev_source=dev_source)
    if scored is not None:
        if scored.dev_records is not None:
            write_scores(out / "scores_dev.jsonl", scored.dev_records)
        write_scores(out / "scores_test.jsonl", scored.test_records)
        atomic_write_json(out / "speed.json", {"e1_scoring": speeds})
    write_e1(out, results, calibration)
    typed = as_results(results)
    return {"mode": "e1", "out": str(out), "methods": {m: r.test.f1 for m, r in typed.methods.items()},
            "results": str(out / "results.json"), "table": str(out / "table.md"),
            "calibration": str(cfg.calibration or out / "calibration.json"), "speed": speeds}


def _e2(cfg: EvaluateConfig, out: Path, progress: bool) -> dict:
    from prismatic_cab.eval.closed_loop.e2 import run_e2
    from prismatic_cab.eval.closed_loop.e2_metrics import summarize_e2

    records, speeds = run_e2(cfg.exports, out, calibration=cfg.calibration or None, switching=cfg.switching,
                             tasks=cfg.task_spec(), episodes_per_task=cfg.episodes_per_task,
                             names=cfg.names or None, readout=cfg.readout, stride=cfg.stride, greedy=cfg.greedy,
                             greedy_actions=cfg.greedy_actions, seed=cfg.seed, batch_size=cfg.batch_size,
                             videos_per_task=cfg.videos_per_task,
                             horizon=cfg.horizon or None, env=cfg.env, control=cfg.control,
                             expert_noise=cfg.expert_noise, overwrite=cfg.overwrite, progress=progress)
    how = {r["export"]: bool(r["how_on"]) for r in records}
    summary = summarize_e2(records, cfg.bootstrap, cfg.seed, how=how)
    atomic_write_json(out / "results.json", {"entries": summary["entries"]})
    atomic_write_text(out / "table.md", summary["table_md"])
    atomic_write_json(out / "speed.json", {"e2": speeds})
    return {"mode": "e2", "out": str(out), "episodes": len(records), "results": str(out / "results.json"),
            "table": str(out / "table.md"), "videos": str(out / "videos"), "speed": speeds}


def _audit(cfg: EvaluateConfig, out: Path, progress: bool) -> dict:
    from prismatic_cab.eval.app import audit
    from prismatic_cab.eval.core.calibration_file import CalibrationFile
    from prismatic_cab.eval.detection.bank import Bank
    from prismatic_cab.eval.detection.scoring import score_bank
    from prismatic_cab.eval.exported.policy import EvalPolicy

    policy = EvalPolicy.load(cfg.export, cfg.names[0] if cfg.names else None)
    if not policy.is_bpt:
        raise ValueError(f"export {cfg.export}: the audit plots a BPT posterior; this export's head is {policy.head}")
    bank = Bank.load(cfg.bank)
    by_name = {e.recording: e for e in bank.episodes}
    missing = [e for e in cfg.episodes if e not in by_name]
    if missing:
        raise ValueError(f"episodes: {missing} are not in {cfg.bank}/bank.json")
    chosen = [by_name[e] for e in cfg.episodes] or list(bank.episodes[:4])
    method = policy.method_names((cfg.readout,))[0]
    if cfg.calibration:   # a missing rule, or one of another head, K, readout or weights: one line, before scoring
        rule = CalibrationFile.load(cfg.calibration).rule_for(method, policy.head, policy.bpt_window, cfg.readout,
                                                              weights=(policy.weights_sha256, cfg.export))
    else:
        raise ValueError("audit: --calibration is needed (the frozen rule whose theta and L are drawn)")
    vocab = policy.policy.completion_head.vocab
    outputs, speed = score_bank(policy, bank, stride=cfg.stride, greedy=cfg.greedy, seed=cfg.seed,
                                batch_size=cfg.batch_size, progress=progress)  # the whole bank: reliability
    atomic_write_json(out / "speed.json", {"audit_scoring": speed})
    by_episode = {o.episode.recording: o for o in outputs}
    rows = []
    for e in chosen:
        o = by_episode[e.recording]
        rows.append(audit.episode_audit(o.posteriors, vocab, rule, o.scores(policy, cfg.readout), e.t_star,
                                        f"{method} on {e.recording} ({e.task})",
                                        out / f"audit_{e.recording.replace('/', '_')}.png", heatmap=cfg.heatmap))
    audit.write_jsonl(out / "audit.jsonl", rows)
    table = audit.reliability([o.posteriors for o in outputs], [o.episode.t_star for o in outputs], vocab)
    atomic_write_json(out / "reliability.json", table)
    audit.reliability_plot(table, out / "reliability.png", f"{policy.name} on {bank.split}")
    return {"mode": "audit", "out": str(out), "plots": [r["plot"] for r in rows],
            "reliability": str(out / "reliability.png"), "ece": table["ece"]}
