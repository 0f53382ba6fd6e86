"""The application: the ``coopdrake`` commands as experiment definitions, the
one runner that builds, simulates, checks and writes them, and the sweep and
robustness engines with their tables and plots.

Layering: this package imports ``coopdrake.diagrams`` and
``coopdrake.systems``; neither imports it.
"""
