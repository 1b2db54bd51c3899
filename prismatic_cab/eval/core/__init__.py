"""Evaluation core, numpy only: the switching rule and readouts, E1 / one-shot metrics, step AUROC / AP, dev-only
calibration, the hierarchical bootstrap, score files, the learnable readout and E1 from score files.

Why a layer of its own: E1 from score files must run (and be tested) without torch or the model stack, so any
detector's per-step scores can be judged. Imports: numpy, ``prismatic_cab.util`` and this package only.
"""
