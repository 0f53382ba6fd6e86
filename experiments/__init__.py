"""The application: the experiment settings beside the cell (``settings``),
the one scenario pipeline from parsed arguments to resolved cases
(``pipeline``, ``flags``), the ``coopdrake`` commands as experiment
definitions (``commands``, ``cli``), the one runner that builds, simulates,
checks and writes a case, the engines that run many cases (``sweep``,
``compare``, ``robustness``, ``stability_study`` over ``cluster``), their
tables and figures, and the LCM hardware path (``lcm_*``).

Layering: this package imports ``coopdrake.analysis``, ``coopdrake.diagrams``
and ``coopdrake.systems``; none of them imports it.
"""
