"""Closed loop: the testbed and MineStudio environments, vectorised rollouts with the switching rule, E2 (single and
composite tasks, resumable) and its metrics. Imports: ``core``, ``exported``, ``sim``, ``data.tasks``, ``util``.
"""
