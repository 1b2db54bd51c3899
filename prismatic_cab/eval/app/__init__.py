"""The application layer of ``vla_scripts/evaluate.py``: its config, the entrypoint (modes e1 / e2 / audit) and the
BPT audit. Imports any evaluation layer; nothing in evaluation imports it.
"""
