"""E1 from score streams: calibrate every method on dev, evaluate the frozen rules on test, CIs, Table 1.

Why two entry points: ``run_e1`` is the only place a rule is chosen (dev bank -> calibration.json);
``evaluate_e1`` takes a frozen ``calibration.json`` and has no way to recalibrate, so a test run
cannot leak test data into (theta, L). Both are pure functions of score records (``scores_io``):
they evaluate any detector, not just this stack's exports.

Outputs (``out_dir``): ``calibration.json`` (``calibration_file.CalibrationFile``), ``results.json`` and
``table.md``. ``results.json`` is ``results.E1Results`` (its one writer and reader; ``evaluate_e1`` returns
its ``to_json()``): ``{"delta", "n_bootstrap", "seed", "n_episodes", "n_events",
"always_fire_f1", "calibrated_by", "groups", "reference", "methods": {m: {"calibration": {kernel,
theta, L, H}, "dev": {...}, "test": {tp, fn, fp, tn, precision, recall, f1, false_completion,
group_f1 {g: f1}, r_worst, oneshot {tp, fn, fp, tn, premature, late, precision, recall, f1},
step_auroc, step_ap, step_base_rate}, "ci": {metric: [lo, hi], "group_f1": {g: [lo, hi]}}}},
"paired": {"ref - m": {metric: {"diff", "ci"}}}}``; every rate is a fraction in [0, 1], undefined
values are null. ``ci`` and ``paired`` also hold ``oneshot_f1``, ``step_auroc`` and ``step_ap``.
A method's ``dev`` (in calibration.json) holds the paper's dev counts and rates of its rule, plus
``oneshot``, ``step_auroc``, ``step_ap`` and ``ci.step_ap`` on dev.

Beside the paper's E1 (never instead; issue 17): the one-shot E1 of the same frozen rule (the first
trigger decides, ``metrics.oneshot_outcome``), the threshold-free step AUROC / AP of the raw score
(``step_ranking``), and the bank's always-fire F1 2E / (2E + N) in the table header -- the floor a
detector must clear on that bank. ``calibrate_by="oneshot_f1"`` chooses the rules by the one-shot
F1 (``calibration``); the criterion is recorded, and a frozen file is reused only for its own.

Choices where the issue is silent (written down here):
- ``method_info`` maps a method to any of ``head``, ``kernel``, ``readout``, ``K`` and
  ``learnable`` (``LearnableReadout.to_json()``, saved into calibration.json); whatever it does not
  give comes from the method's name (``results.MethodId``): ``NAME/k``
  with k a BPT readout -> head "bpt", kernel k; a baseline score name (binary, hazard, progress,
  signed_distance, also as ``NAME/...`` or with "-") -> that head; anything else -> head and
  kernel "score" (a detector's own per-step score). K is null unless given.
- The reference of the paired differences is ``reference_method`` or else the first method whose
  name ends in "/full" (None: no paired section). Differences are reference minus each other.
- All methods must score the same test episodes with the same task and t* (E1's shared bank);
  episodes are aligned by id. Dev and test must not share an episode id.
- ``run_e1`` refuses to overwrite an existing ``out_dir/calibration.json`` (a frozen rule)
  unless ``recalibrate=True``.

Nothing is written before every check passed (issue 20, case 3). Why: a refused rerun rewrote the
folder's score files before refusing, and a test-side error left a ``calibration.json`` behind
that refused the corrected rerun. So ``calibrate_and_evaluate`` checks (``check_e1_inputs``: a
non-empty dev and test set, every test method scored on dev, no shared episode id), calibrates and
evaluates in memory, and only ``write_e1`` writes -- each file atomically, ``calibration.json``
last, so a failure before it never leaves a frozen rule behind. ``evaluate_e1`` checks the frozen
file first (criterion, a rule for every test method, no test episode among its dev episodes:
``CalibrationFile.check_test_episodes``; with exports, their weights). ``calibration.json``
records its provenance (``calibration`` module docstring): the dev source given as
``dev_source`` (default: the dev score file's path; null for records in memory), the dev episode
ids, each method's dev stream sha256 and, from ``method_info`` of exports, the export and its
weights sha256.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from prismatic_cab.eval.core.bootstrap import (
    DEFAULT_REPLICATES,
    bootstrap_e1,
    ci_pair,
    format_pm,
    percentile_ci,
    replicate_weights,
)
from prismatic_cab.eval.core.calibration import DEFAULT_L_GRID, calibrate, check_criterion, validate_L_grid
from prismatic_cab.eval.core.calibration_file import (
    CalibrationEntry,
    CalibrationFile,
    DevProvenance,
    MethodProvenance,
    MissingRuleError,
)
from prismatic_cab.eval.core.metrics import (
    DELTA,
    GROUPS,
    E1Indicators,
    always_fire_f1,
    e1_summary,
    episode_indicators,
    nan_to_none,
    oneshot_indicators,
    oneshot_summary,
)
from prismatic_cab.eval.core.results import E1Results, MethodId, MethodResult, OneShotMetrics, TestMetrics, as_results
from prismatic_cab.eval.core.scores_io import ScoreRecord, group_by_method, read_scores, stream_sha256
from prismatic_cab.eval.core.step_ranking import PooledSteps
from prismatic_cab.eval.core.switching import BASELINE_SCORES, EXTERNAL_SCORE, SwitchRule, triggers
from prismatic_cab.util.io import atomic_write_json, atomic_write_text

CALIBRATION_FILE = "calibration.json"
RESULTS_FILE = "results.json"
TABLE_FILE = "table.md"
_GROUP_ABBREV = {"craft": "Cr", "combat": "Co", "mine": "Mi", "smelt": "Sm"}


def method_defaults(method: str) -> dict:
    """head / kernel / readout / K implied by a method's name (see the module docstring)."""
    readout = MethodId.parse(method).readout
    if readout is not None:
        return {"head": "bpt", "kernel": readout, "readout": readout, "K": None}
    last = method.rsplit("/", 1)[-1]
    for part in (last.replace("-", "_"), method.replace("-", "_")):
        if part in BASELINE_SCORES:
            return {"head": part, "kernel": part, "readout": None, "K": None}
    return {"head": EXTERNAL_SCORE, "kernel": EXTERNAL_SCORE, "readout": None, "K": None}


def _info(method: str, method_info: Mapping[str, Mapping] | None) -> dict:
    info = method_defaults(method)
    info.update(dict((method_info or {}).get(method, {})))
    return info


def _records(x: Sequence[ScoreRecord] | str | Path, split: str) -> tuple[list[ScoreRecord], str]:
    """The records and the name refusals give them: the score file, or "the <split> records" (in memory)."""
    if isinstance(x, (str, Path)):
        return read_scores(x), str(x)
    return list(x), f"the {split} score records"


def _export_identity(method: str, info: Mapping) -> tuple[str | None, str | None]:
    """(export folder, weights sha256) of a method scored from an export (``e1_exports``), (None, None) otherwise."""
    if ("export" in info) != ("weights_sha256" in info):
        raise ValueError(f"method_info[{method!r}]: 'export' and 'weights_sha256' are given together (a method "
                         f"scored from an export) or not at all")
    return (str(info["export"]), info["weights_sha256"]) if "export" in info else (None, None)


def dev_detection_metrics(records: Sequence[ScoreRecord], rule: SwitchRule, delta: int = DELTA, *,
                          bootstrap: int = DEFAULT_REPLICATES, seed: int = 0) -> dict:
    """A rule's one-shot E1 and the raw score's step AUROC / AP (with ``ci.step_ap``) on one method's dev streams."""
    recs = sorted(records, key=lambda r: r.episode)
    scores, t_stars, tasks = [r.scores for r in recs], [r.t_star for r in recs], [r.task for r in recs]
    oneshot = oneshot_summary(oneshot_indicators([triggers(s, rule) for s in scores], t_stars, tasks, delta))
    pooled = PooledSteps.from_streams(scores, t_stars, delta)
    point = pooled.point()
    out = {"oneshot": oneshot, "step_auroc": nan_to_none(point["auroc"]), "step_ap": nan_to_none(point["ap"]),
           "step_base_rate": float(pooled.positive.mean())}
    if bootstrap:
        lo, hi = percentile_ci(pooled.metrics(replicate_weights(tasks, bootstrap, seed))["ap"])
        out["ci"] = {"step_ap": ci_pair(lo, hi)}
    return out


def calibrate_methods(dev_records: Sequence[ScoreRecord], *, L_grid: Sequence[int] = DEFAULT_L_GRID,
                      delta: int = DELTA, method_info: Mapping[str, Mapping] | None = None,
                      H: int = 0, criterion: str = "f1", bootstrap: int = DEFAULT_REPLICATES,
                      seed: int = 0, dev_source: str | None = None) -> CalibrationFile:
    """One frozen rule per method from its dev score streams, chosen by ``criterion`` ("f1": the paper's),
    with the file's provenance (``dev_source``: the dev bank or score file; None for records in memory)."""
    if not dev_records:
        raise ValueError(f"{dev_source or 'the dev score records'}: no dev score records; E1 calibrates every "
                         f"method's rule on its dev scores")
    grid = validate_L_grid(L_grid, delta)
    out = CalibrationFile(delta=delta, criterion=check_criterion(criterion), L_grid=grid,
                          provenance=DevProvenance(dev_source, tuple(sorted({r.episode for r in dev_records}))))
    for method, recs in group_by_method(dev_records).items():
        info = _info(method, method_info)
        export, weights = _export_identity(method, info)
        cal = calibrate([r.scores for r in recs], [r.t_star for r in recs], info["kernel"], L_grid=grid,
                        delta=delta, H=H, criterion=criterion)
        dev = {**cal.dev, **dev_detection_metrics(recs, cal.rule, delta, bootstrap=bootstrap, seed=seed)}
        provenance = MethodProvenance(stream_sha256(recs), export, weights)
        out.add(CalibrationEntry(method, cal.rule, info["head"], info.get("K"), info.get("readout"), dev,
                                 cal.grid, info.get("learnable"), provenance))
    return out


def check_e1_inputs(dev: Sequence[ScoreRecord], dev_name: str, test: Sequence[ScoreRecord], test_name: str) -> None:
    """Refuse, before anything is calibrated or written: an empty side, a test method without dev scores, a
    shared episode."""
    for records, name, split in ((dev, dev_name, "dev"), (test, test_name, "test")):
        if not records:
            raise ValueError(f"{name}: no {split} score records (an empty file); E1 needs every method's scores "
                             f"on the dev bank (to calibrate) and on the test bank")
    dev_methods = group_by_method(dev)
    missing = [m for m in group_by_method(test) if m not in dev_methods]
    if missing:
        raise ValueError(f"{test_name}: method {missing[0]!r} has no dev scores in {dev_name} (dev has "
                         f"{sorted(dev_methods)}); its rule is calibrated on dev only: score it on the dev bank too, "
                         f"or leave it out of the test scores")
    shared = sorted({r.episode for r in dev} & {r.episode for r in test})
    if shared:
        raise ValueError(f"{dev_name} and {test_name}: dev and test share episode ids {shared[:5]} ({len(shared)} "
                         f"in all); calibration must not see test episodes")


def _aligned(by_method: Mapping[str, list[ScoreRecord]]) -> tuple[list[str], list[str], list[int | None]]:
    """Episode ids, tasks and t* of the shared test bank; refuses methods on different banks."""
    methods = list(by_method)
    first = by_method[methods[0]]
    episodes = sorted(r.episode for r in first)
    meta = {r.episode: (r.task, r.t_star) for r in first}
    for m in methods[1:]:
        mine = {r.episode: (r.task, r.t_star) for r in by_method[m]}
        if set(mine) != set(meta):
            missing, extra = sorted(set(meta) - set(mine))[:5], sorted(set(mine) - set(meta))[:5]
            raise ValueError(f"method {m!r} is not scored on the same episodes as {methods[0]!r} "
                             f"(missing e.g. {missing}, extra e.g. {extra}); E1 needs one shared bank")
        bad = [e for e in episodes if mine[e] != meta[e]][:5]
        if bad:
            raise ValueError(f"methods {methods[0]!r} and {m!r} disagree on the task or t* of episodes {bad}")
    return episodes, [meta[e][0] for e in episodes], [meta[e][1] for e in episodes]


def default_reference(methods: Sequence[str]) -> str | None:
    """The first method of a full-readout row (``NAME/full``)."""
    return next((m for m in methods if MethodId.parse(m).readout == "full"), None)


def _refuse_uncalibrated(cal: CalibrationFile, methods: Sequence[str], test_name: str) -> None:
    uncalibrated = [m for m in methods if m not in cal.entries]
    if uncalibrated:
        raise MissingRuleError(f"{cal.where()}: field 'methods' has no rule for method {uncalibrated[0]!r}, which "
                               f"{test_name} scores (calibrated: {sorted(cal.entries)}); calibrate it on dev, or "
                               f"leave it out of the test scores")


def _frozen_rules(cal: CalibrationFile, methods: Sequence[str],
                  method_info: Mapping[str, Mapping] | None) -> dict[str, SwitchRule]:
    """Every test method's frozen rule (head / K / readout and -- for methods of exports -- weights checked)."""
    rules: dict[str, SwitchRule] = {}
    for m in methods:
        if method_info is not None and m in method_info:
            info = _info(m, method_info)
            export, weights = _export_identity(m, info)
            rules[m] = cal.rule_for(m, info["head"], info.get("K"), info.get("readout"),
                                    weights=(weights, export) if export is not None else None)
        else:
            rules[m] = cal.entry(m).rule
    return rules


def _score_methods(by_method: Mapping[str, list[ScoreRecord]], rules: Mapping[str, SwitchRule], episodes: list[str],
                   tasks: list[str], t_stars: list[int | None], delta: int) -> tuple[dict, dict, dict]:
    """Per method: the paper's E1 indicators, the one-shot indicators and the pooled steps of the test bank."""
    indicators, oneshot, steps = {}, {}, {}
    for m, rule in rules.items():
        rec = {r.episode: r for r in by_method[m]}
        fired = [triggers(rec[e].scores, rule) for e in episodes]
        rows = [episode_indicators(f, t, delta) for f, t in zip(fired, t_stars)]
        arr = np.array(rows, dtype=bool).reshape(len(episodes), 3)
        indicators[m] = E1Indicators(arr[:, 0], arr[:, 1], arr[:, 2], np.asarray(tasks, dtype=object))
        oneshot[m] = oneshot_indicators(fired, t_stars, tasks, delta)
        steps[m] = PooledSteps.from_streams([rec[e].scores for e in episodes], t_stars, delta)
    return indicators, oneshot, steps


def _test_metrics(indicators: E1Indicators, oneshot, steps: PooledSteps, point: Mapping) -> TestMetrics:
    summary = e1_summary(indicators)
    return TestMetrics(summary["tp"], summary["fn"], summary["fp"], summary["tn"], point["precision"],
                       point["recall"], point["f1"], point["false_completion"], point["group_f1"], point["r_worst"],
                       OneShotMetrics.from_json(oneshot_summary(oneshot), "oneshot"), point["step_auroc"],
                       point["step_ap"], float(steps.positive.mean()))


def evaluate_e1_results(test_records: Sequence[ScoreRecord] | str | Path, calibration: CalibrationFile | str | Path,
                        *, bootstrap: int = DEFAULT_REPLICATES, seed: int = 0, reference_method: str | None = None,
                        method_info: Mapping[str, Mapping] | None = None,
                        calibrate_by: str | None = None) -> E1Results:
    """``evaluate_e1`` without writing, typed (``E1Results``)."""
    cal = calibration if isinstance(calibration, CalibrationFile) else CalibrationFile.load(calibration)
    if calibrate_by is not None:
        cal.check_criterion(calibrate_by)
    test_recs, test_name = _records(test_records, "test")
    by_method = group_by_method(test_recs)
    if not by_method:
        raise ValueError(f"{test_name}: no test score records to evaluate")
    methods = list(by_method)
    _refuse_uncalibrated(cal, methods, test_name)
    cal.check_test_episodes({r.episode for r in test_recs}, test_name)
    rules = _frozen_rules(cal, methods, method_info)
    episodes, tasks, t_stars = _aligned(by_method)
    indicators, oneshot, steps = _score_methods(by_method, rules, episodes, tasks, t_stars, cal.delta)
    reference = reference_method if reference_method is not None else default_reference(methods)
    boot = bootstrap_e1(indicators, bootstrap, seed, reference, oneshot=oneshot, steps=steps)
    n_events = int(sum(t is not None for t in t_stars))
    rows = {m: MethodResult(rules[m], cal.entry(m).dev,
                            _test_metrics(indicators[m], oneshot[m], steps[m], boot["methods"][m]["point"]),
                            boot["methods"][m]["ci"]) for m in methods}
    return E1Results(cal.delta, int(bootstrap), seed, len(episodes), n_events, always_fire_f1(n_events, len(episodes)),
                     cal.criterion, boot["groups"], reference, str(cal.path) if cal.path else None, rows,
                     boot["paired"])


def evaluate_e1(test_records: Sequence[ScoreRecord] | str | Path, calibration: CalibrationFile | str | Path,
                out_dir: str | Path | None = None, *, bootstrap: int = DEFAULT_REPLICATES, seed: int = 0,
                reference_method: str | None = None, method_info: Mapping[str, Mapping] | None = None,
                calibrate_by: str | None = None) -> dict:
    """Evaluate frozen rules on test score streams (no recalibration possible); writes results if ``out_dir``.

    ``calibrate_by`` (if given) must be the criterion the frozen file was chosen by. Every check
    (criterion, a rule per test method, no test episode among the file's dev episodes, head / K /
    readout and -- for methods of exports -- weights) runs before anything is computed or written.
    Returns ``results.json``'s content (``E1Results.to_json()``)."""
    results = evaluate_e1_results(test_records, calibration, bootstrap=bootstrap, seed=seed,
                                  reference_method=reference_method, method_info=method_info,
                                  calibrate_by=calibrate_by)
    if out_dir is not None:
        write_e1(out_dir, results)
    return results.to_json()


def write_e1(out_dir: str | Path, results: E1Results | Mapping, calibration: CalibrationFile | None = None) -> None:
    """``results.json``, ``table.md`` and (a run that calibrated) ``calibration.json``, last: each atomically,
    and the frozen rule only once everything before it is written."""
    out_dir, results = Path(out_dir), as_results(results)
    atomic_write_json(out_dir / RESULTS_FILE, results.to_json())
    atomic_write_text(out_dir / TABLE_FILE, e1_table(results))
    if calibration is not None:
        calibration.save(out_dir / CALIBRATION_FILE)


def check_calibration_free(out_dir: str | Path, recalibrate: bool) -> None:
    """Refuse to replace ``out_dir/calibration.json`` (a frozen rule) unless ``recalibrate``."""
    cal_path = Path(out_dir) / CALIBRATION_FILE
    if cal_path.exists() and not recalibrate:
        raise FileExistsError(f"{cal_path} already holds a frozen calibration; evaluate test scores with "
                              f"evaluate_e1(..., calibration={str(cal_path)!r}) or pass recalibrate=True")


def calibrate_and_evaluate(dev_records: Sequence[ScoreRecord] | str | Path,
                           test_records: Sequence[ScoreRecord] | str | Path, out_dir: str | Path, *,
                           bootstrap: int = DEFAULT_REPLICATES, seed: int = 0, L_grid: Sequence[int] = DEFAULT_L_GRID,
                           delta: int = DELTA, reference_method: str | None = None,
                           method_info: Mapping[str, Mapping] | None = None, calibrate_by: str = "f1",
                           dev_source: str | None = None) -> tuple[CalibrationFile, dict]:
    """``run_e1`` without writing: the checks, the calibration (to be saved as ``out_dir/calibration.json``)
    and the test results. ``dev_source`` defaults to the dev score file's path (None for records in memory)."""
    dev, dev_name = _records(dev_records, "dev")
    test, test_name = _records(test_records, "test")
    check_e1_inputs(dev, dev_name, test, test_name)
    if dev_source is None and isinstance(dev_records, (str, Path)):
        dev_source = str(dev_records)
    cal = calibrate_methods(dev, L_grid=L_grid, delta=delta, method_info=method_info, criterion=calibrate_by,
                            bootstrap=bootstrap, seed=seed, dev_source=dev_source)
    cal.path = Path(out_dir) / CALIBRATION_FILE   # where it will be written (results.json names it)
    results = evaluate_e1(test, cal, None, bootstrap=bootstrap, seed=seed, reference_method=reference_method,
                          method_info=method_info)
    return cal, results


def run_e1(dev_records: Sequence[ScoreRecord] | str | Path, test_records: Sequence[ScoreRecord] | str | Path,
           out_dir: str | Path, *, bootstrap: int = DEFAULT_REPLICATES, seed: int = 0,
           L_grid: Sequence[int] = DEFAULT_L_GRID, delta: int = DELTA, reference_method: str | None = None,
           method_info: Mapping[str, Mapping] | None = None, recalibrate: bool = False,
           calibrate_by: str = "f1", dev_source: str | None = None) -> dict:
    """Calibrate on dev, freeze to ``out_dir/calibration.json``, evaluate on test (results.json, table.md).

    Nothing is written unless every check passed and the test evaluation succeeded."""
    check_calibration_free(out_dir, recalibrate)
    cal, results = calibrate_and_evaluate(dev_records, test_records, out_dir, bootstrap=bootstrap, seed=seed,
                                          L_grid=L_grid, delta=delta, reference_method=reference_method,
                                          method_info=method_info, calibrate_by=calibrate_by, dev_source=dev_source)
    write_e1(out_dir, results, cal)
    return results


def _bold_if(text: str, best: bool) -> str:
    return f"**{text}**" if best else text


def e1_table(results: E1Results | Mapping) -> str:
    """Markdown table shaped like the paper's Table 1 (E1 columns), percent with ± half-widths."""
    results = as_results(results)
    methods = results.methods
    groups = [g for g in GROUPS if g in results.groups] + [g for g in results.groups if g not in GROUPS]
    label = "/".join(_GROUP_ABBREV.get(g, g) for g in groups)

    def best(metric, pick):
        vals = [v.test.value(metric) for v in methods.values() if v.test.value(metric) is not None]
        return pick(vals) if vals else None

    best_f1, best_fc, best_r = best("f1", max), best("false_completion", min), best("r_worst", min)
    best_ap = best("step_ap", max)
    best_os = max((v.test.oneshot.f1 for v in methods.values()), default=None)
    base = next(iter(methods.values())).test.step_base_rate if methods else None
    lines = [f"E1 on {results.n_episodes} test episodes ({results.n_events} with an event), Δ = "
             f"{results.delta}; 95% hierarchical-bootstrap CIs ({results.n_bootstrap} replicates) as ± "
             f"half-width; single global (θ, L) per method calibrated on dev by {results.calibrated_by}. "
             f"Always-fire F1 on this bank: {format_pm(results.always_fire_f1)} (2E / (2E + N)); one-shot F1 "
             f"reads the first trigger only; step AUROC / AP rank the raw per-step score (in-window base rate "
             f"{format_pm(base, percent=False, digits=3)}).", "",
             f"| Method | E1: F1↑ | E1: FP↓ | E1: F1 ({label})↑ | E1: R_worst↓ | One-shot F1↑ | Premature↓ | "
             "Step AUROC↑ | Step AP↑ | θ | L |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for m, v in methods.items():
        t, ci = v.test, v.ci
        gf = "/".join(format_pm(t.group_f1.get(g)) if g in t.group_f1 else "—" for g in groups)
        lines.append("| " + " | ".join([
            m, _bold_if(format_pm(t.f1, ci["f1"]), t.f1 == best_f1),
            _bold_if(format_pm(t.false_completion, ci["false_completion"]),
                     t.false_completion is not None and t.false_completion == best_fc),
            gf, _bold_if(format_pm(t.r_worst, ci["r_worst"]), t.r_worst is not None and t.r_worst == best_r),
            _bold_if(format_pm(t.oneshot.f1, v.ci_of("oneshot_f1")), t.oneshot.f1 == best_os),
            f"{t.oneshot.premature}/{t.n_events}",
            format_pm(t.step_auroc, v.ci_of("step_auroc"), percent=False, digits=3),
            _bold_if(format_pm(t.step_ap, v.ci_of("step_ap"), percent=False, digits=3),
                     t.step_ap is not None and t.step_ap == best_ap),
            f"{v.calibration.theta:.4g}", str(v.calibration.L)]) + " |")
    return "\n".join(lines + _paired_lines(results)) + "\n"


def _paired_lines(results: E1Results) -> list[str]:
    """The paired-differences table under Table 1 (none without a reference)."""
    if not results.paired:
        return []
    lines = ["", f"Paired differences (percentage points, same resampled episodes): {results.reference} "
                 "minus each method; [2.5, 97.5] percentiles.", "",
             "| Difference | ΔF1 | ΔFP | ΔR_worst | ΔOne-shot F1 | ΔStep AP (×100) |", "|---|---|---|---|---|---|"]
    for name, d in results.paired.items():
        cells = [diff_cell(d[k]) for k in ("f1", "false_completion", "r_worst", "oneshot_f1", "step_ap")]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def diff_cell(d: Mapping) -> str:
    """A paired difference ``{"diff", "ci"}`` (fractions) as signed percentage points with its CI."""
    if d["diff"] is None:
        return "n/a"
    lo, hi = d["ci"]
    ci = f" [{lo * 100:+.1f}, {hi * 100:+.1f}]" if lo is not None and hi is not None else ""
    return f"{d['diff'] * 100:+.1f}{ci}"
