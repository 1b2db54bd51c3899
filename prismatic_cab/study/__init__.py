"""The testbed study of issue 11 (``vla_scripts/run_study.py``): presets, the resumable stage pipeline, the report.

Kept apart from ``eval`` and ``training`` because it only orchestrates their entrypoints (as subprocesses)
and never imports torch: a finished study re-checks its done markers in seconds.
"""
