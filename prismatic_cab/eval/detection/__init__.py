"""Detection: rollout banks (their format and their building by rollouts of experts and exports), scoring a bank
with an export, and E1 from exports. Imports: ``core``, ``exported``, ``closed_loop`` (banks are recorded by
rollouts), ``data``, ``sim``, ``util``.
"""
