"""Evaluation: CaB-When switching, dev-only calibration, E1 on a rollout bank, E2 in closed loop,
hierarchical-bootstrap CIs and the BPT audit, in five layers (each imports only the ones before it):

- ``core``        numpy only: the switching rule, E1/one-shot metrics, step ranking, calibration, bootstrap,
                  score files, the learnable readout and E1 from score files. Scores any detector's per-step
                  scores; imports neither torch nor the model (``tests/test_eval_layers.py`` checks it).
- ``exported``    an export loaded as an evaluation policy (torch): the only door to the model.
- ``closed_loop`` environments (testbed, MineStudio adapter), vectorised rollouts, E2 and its metrics.
- ``detection``   rollout banks (format, building by rollouts), scoring banks with exports, E1 from exports.
- ``app``         the entrypoint's config, the entrypoint itself, the BPT audit.

Evaluation loads only exports (``prismatic_cab.export``) and never imports ``prismatic_cab.training``.
Import the modules by path; no package here imports anything at import time.
"""
