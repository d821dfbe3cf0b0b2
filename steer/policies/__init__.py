"""Learned policies, one folder per policy in the lerobot style (``configuration_*.py`` + ``modeling_*.py``).

Importing this package is light: torch loads only when a ``modeling_*`` module is imported.
"""
