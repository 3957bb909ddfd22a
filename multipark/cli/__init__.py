"""The ``multipark`` command line (DESIGN.md §6)."""
