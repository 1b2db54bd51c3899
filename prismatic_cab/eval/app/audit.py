"""Qualitative audit of the completion interface: per-episode BPT timelines and a reliability plot.

Per episode (paper appendix "Qualitative Audit"): the posterior p_t(y) over time as stacked
Before / Hit / After / OW mass (or the full class heat map), the readout score s_t, the
aggregate S_t with the frozen threshold theta, the E1 triggers (switching OFF) and t*; plus one
jsonl line per episode with the same numbers, so a plot can always be checked against data.

Reliability: the predicted in-window mass 1 - p_t(OW) (the posterior's belief that t lies within
the BPT window, |t - t*| <= K - 1) binned into ten bins, against the observed frequency of
in-window steps in each bin, over every step of a bank.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from prismatic_cab.completion.bpt import BPTVocab  # noqa: E402
from prismatic_cab.eval.core.switching import SwitchRule, aggregate, triggers  # noqa: E402
from prismatic_cab.util.io import atomic_write_bytes, atomic_write_text  # noqa: E402


def phase_masses(posteriors: np.ndarray, vocab: BPTVocab) -> dict[str, np.ndarray]:
    """(T, |Y|) -> Before / Hit / After / OW mass per step (they sum to 1)."""
    ids = np.arange(vocab.size)
    return {"Before": posteriors[:, ids < vocab.hit_id].sum(1), "Hit": posteriors[:, vocab.hit_id],
            "After": posteriors[:, (ids > vocab.hit_id) & (ids != vocab.ow_id)].sum(1),
            "OW": posteriors[:, vocab.ow_id]}


def _save(fig, path: Path) -> Path:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def episode_audit(posteriors: np.ndarray, vocab: BPTVocab, rule: SwitchRule, scores: np.ndarray,
                  t_star: int | None, title: str, path: Path, heatmap: bool = False) -> dict:
    """One episode's audit PNG; returns its numbers (the jsonl line)."""
    S = aggregate(scores, rule.L)
    fired = triggers(scores, rule)
    trigger_steps = np.nonzero(fired)[0]
    t = np.arange(len(scores))
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    if heatmap:
        ax0.imshow(posteriors.T, aspect="auto", origin="lower", cmap="viridis", interpolation="nearest",
                   extent=(-0.5, len(t) - 0.5, -0.5, vocab.size - 0.5))
        ax0.set_ylabel("BPT class (Before .. Hit .. After, OW)")
    else:
        masses = phase_masses(posteriors, vocab)
        ax0.stackplot(t, *masses.values(), labels=list(masses), colors=["#4c72b0", "#dd8452", "#55a868", "#bbbbbb"])
        ax0.set_ylabel("p_t(y)")
        ax0.set_ylim(0, 1)
        ax0.legend(loc="upper left", fontsize=7, ncol=4)
    ax1.plot(t, scores, lw=0.8, label="s_t")
    ax1.plot(t, S, lw=1.2, label=f"S_t (L={rule.L})")
    ax1.axhline(rule.theta, color="k", ls="--", lw=0.8, label=f"theta={rule.theta:.3g}")
    if len(trigger_steps):
        first = trigger_steps[:1]
        ax1.scatter(first, S[first], color="red", zorder=3, label=f"trigger t={first[0]}")
    for ax in (ax0, ax1):
        if t_star is not None:
            ax.axvline(t_star, color="red", lw=1.0, alpha=0.7)
    ax1.set_xlabel("step" + (f" (t* = {t_star})" if t_star is not None else " (no event)"))
    ax1.legend(loc="upper left", fontsize=7, ncol=4)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    _save(fig, path)
    return {"episode": title, "t_star": t_star, "rule": rule.to_json(), "scores": [float(x) for x in scores],
            "S": [float(x) for x in S], "first_trigger": int(trigger_steps[0]) if len(trigger_steps) else None,
            "triggers": [int(x) for x in trigger_steps], "plot": str(path)}


def reliability(posteriors: list[np.ndarray], t_stars: list[int | None], vocab: BPTVocab,
                bins: int = 10) -> dict:
    """Binned predicted in-window mass vs observed in-window frequency over all steps."""
    pred, obs = [], []
    for p, t_star in zip(posteriors, t_stars):
        pred.append(1.0 - p[:, vocab.ow_id])
        d = np.arange(len(p)) - (t_star if t_star is not None else -10**9)
        obs.append((np.abs(d) <= vocab.K - 1).astype(np.float64))
    pred, obs = np.concatenate(pred), np.concatenate(obs)
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(pred, edges[1:-1]), 0, bins - 1)
    rows = []
    for b in range(bins):
        m = which == b
        rows.append({"lo": float(edges[b]), "hi": float(edges[b + 1]), "n": int(m.sum()),
                     "predicted": float(pred[m].mean()) if m.any() else None,
                     "observed": float(obs[m].mean()) if m.any() else None})
    n = max(len(pred), 1)
    ece = sum(r["n"] / n * abs(r["predicted"] - r["observed"]) for r in rows if r["n"])
    return {"bins": rows, "ece": ece, "steps": int(len(pred))}


def reliability_plot(table: dict, path: Path, title: str) -> Path:
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    rows = [r for r in table["bins"] if r["n"]]
    ax.plot([0, 1], [0, 1], color="k", ls="--", lw=0.8)
    ax.plot([r["predicted"] for r in rows], [r["observed"] for r in rows], marker="o")
    ax.set_xlabel("predicted in-window mass 1 - p(OW)")
    ax.set_ylabel("observed in-window frequency")
    ax.set_title(f"{title}\nECE {table['ece']:.3f} over {table['steps']} steps", fontsize=9)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    fig.tight_layout()
    return _save(fig, path)


def write_jsonl(path: Path, rows: list[dict]) -> Path:
    return atomic_write_text(path, "".join(json.dumps(r) + "\n" for r in rows))
