"""An export loaded as an evaluation policy (torch): the only place evaluation touches the model stack.

Imports: ``core``, ``prismatic_cab.export``, ``models``, ``data.preprocess`` (the training preprocessing, shared).
"""
