"""prismatic_cab: training and evaluation stack for CaB (Completion at the Boundary).

The tree explains the architecture, one layer per folder:
``conf`` (draccus configs), ``actions`` (structured keyboard/mouse tokens), ``completion``
(Boundary-Phase Tokens and baseline targets), ``models`` (the PaliGemma policy), ``overwatch``
(rank-aware logging) and ``util`` (small shared helpers).
"""

__version__ = "0.1.0"
