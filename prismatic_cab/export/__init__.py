"""Export of trainable-module weights (safetensors) and the loader the evaluation entrypoint uses."""

from prismatic_cab.export.exporter import export_checkpoint
from prismatic_cab.export.loader import load_exported_policy

__all__ = ["export_checkpoint", "load_exported_policy"]
