"""Each E1 method row against its two controls, paired by episode (issue 18): the constant score (fire at every
step) and the row's own scores shuffled across episodes.

Why paired: two detectors scored on the same bank share that bank's luck (which episodes hold an event, how early),
so the difference resampled episode by episode has a far narrower CI than the two rows' own CIs, and it is what
issue 18 asks of a learned row: "a paired F1 difference with its CI above 0". A row is "learned" only if its paired
F1 difference clears both controls (above the constant: it beats firing everywhere; above its shuffle: its scores
belong to their own episodes). Frozen dev rules throughout: the controls folder's calibration is reused, never redone.
"""

from __future__ import annotations

from pathlib import Path

from prismatic_cab.eval.core.e1 import evaluate_e1_results
from prismatic_cab.eval.core.results import CONSTANT_CONTROL, E1Results, MethodId, is_control
from prismatic_cab.eval.core.scores_io import ScoreRecord, read_scores

PAIRED_METRICS = ("f1", "oneshot_f1", "step_ap")


def paired_against(records: list[ScoreRecord], calibration: Path, method_row: str, others: tuple[str, ...],
                   bootstrap: int) -> dict[str, dict]:
    """Paired bootstrap of ``method_row`` minus each of ``others`` on the test ``records`` (frozen rules)."""
    test = [r for r in records if r.method in (method_row, *others)]
    res = evaluate_e1_results(test, calibration, bootstrap=bootstrap, seed=0, reference_method=method_row)
    return {other: res.paired_of(other) for other in others}


def paired_against_constant(ctrl: Path, method_row: str, bootstrap: int) -> dict:
    """``method_row`` minus the constant control on ``ctrl``'s test scores (``e1_controls``' layout)."""
    records = read_scores(ctrl / "scores_test.jsonl")
    return paired_against(records, ctrl / "eval" / "calibration.json", method_row, (CONSTANT_CONTROL,),
                          bootstrap)[CONSTANT_CONTROL]


def _above_zero(diff: dict) -> bool:
    return diff["ci"][0] is not None and diff["ci"][0] > 0


def learned_status(minus_constant_f1: dict, minus_shuffled_f1: dict) -> str:
    """"learned" iff both paired F1 differences ({"diff", "ci"}) have a CI above 0."""
    return "learned" if _above_zero(minus_constant_f1) and _above_zero(minus_shuffled_f1) else "not learned"


def versus_controls(ctrl: Path) -> dict[str, dict]:
    """Per method row of ``ctrl`` (the study's ``e1_controls`` folder): its test F1 and the controls' (value, CI),
    its paired differences against both, and "learned" / "not learned". The bootstrap size is the folder's own."""
    results = E1Results.load(ctrl / "eval" / "results.json")
    records = read_scores(ctrl / "scores_test.jsonl")

    def f1(key: str) -> tuple:
        row = results.row(key)
        return row.test.f1, row.ci_of("f1")
    rows = {}
    for key in results.methods:
        if is_control(key):
            continue
        shuffled = MethodId.parse(key).shuffled()
        paired = paired_against(records, ctrl / "eval" / "calibration.json", key, (CONSTANT_CONTROL, shuffled),
                                results.n_bootstrap)
        minus_constant = {m: paired[CONSTANT_CONTROL][m] for m in PAIRED_METRICS}
        minus_shuffled = {m: paired[shuffled][m] for m in PAIRED_METRICS}
        rows[key] = {"f1": f1(key), "constant": f1(CONSTANT_CONTROL), "shuffled": f1(shuffled),
                     "minus_constant": minus_constant, "minus_shuffled": minus_shuffled,
                     "status": learned_status(minus_constant["f1"], minus_shuffled["f1"])}
    return rows
