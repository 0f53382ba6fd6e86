"""Shared test settings: hypothesis runs are repeatable and never timed."""

from hypothesis import settings

settings.register_profile("coopdrake", deadline=None, derandomize=True, max_examples=60)
settings.load_profile("coopdrake")
