"""The evaluation entrypoint's package: CaB-When switching, dev-only calibration, E1 on a rollout bank, E2 in
closed loop, hierarchical-bootstrap CIs and the BPT audit.

Layering: evaluation loads only exports (``prismatic_cab.export.load_exported_policy``) and never
imports ``prismatic_cab.training``. The switching rule, the metrics, the calibration and the
bootstrap are numpy only (``switching``, ``metrics``, ``calibration``, ``bootstrap``, ``e1``,
``scores_io``, ``learnable_readout``), so they score any detector's per-step scores; torch
appears only where a policy is queried (``policy``, ``scoring``, ``rollout``). Import the modules
by path; this package imports nothing at import time.
"""
