"""Analyses of the control stack's subsystems (the allocator's stability),
built on ``coopdrake.diagrams`` and ``coopdrake.systems``."""
