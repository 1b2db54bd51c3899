"""Export of trainable-module weights (safetensors) and the loader the evaluation entrypoint uses.

Import by module: ``prismatic_cab.export.exporter`` (needs the training code, to read checkpoints)
and ``prismatic_cab.export.loader`` (does not: evaluation imports only this one).
"""
