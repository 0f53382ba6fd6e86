"""Cases as the commands plan them, for tests: through the one pipeline
(``experiments/pipeline.py``), resolved once."""

from coopdrake.experiments.pipeline import plan
from coopdrake.experiments.settings import CaseScenario, load_case_scenario


def planned(base=None, command: str = "hold", every: dict | None = None):
    """The one resolved case of ``command`` on ``base`` (a CaseScenario,
    YAML text, or None: the Sec. V default) with ``every`` (dotted path ->
    value) set on it."""
    if base is None:
        base = CaseScenario()
    elif isinstance(base, str):
        base = load_case_scenario(data=base)
    ((_, scenario),) = plan(base, command, every=every)
    return scenario


def planned_cases(base=None, command: str = "hold", every: dict | None = None):
    """Every (name, resolved scenario) case of ``command`` (``planned``)."""
    if base is None:
        base = CaseScenario()
    elif isinstance(base, str):
        base = load_case_scenario(data=base)
    return plan(base, command, every=every)
