"""The tutorials under the test command: short mode (their own check of
``COOPDRAKE_TUTORIAL_SHORT``), as Drake's tutorials shorten under test."""

import os

os.environ.setdefault("COOPDRAKE_TUTORIAL_SHORT", "1")
