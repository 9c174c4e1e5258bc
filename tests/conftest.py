"""Test-wide settings: property tests are derandomized so every run draws the same cases."""

import sys
from pathlib import Path

from hypothesis import settings

# tests/catalogue.py and other helpers import as top-level modules.
sys.path.insert(0, str(Path(__file__).resolve().parent))

settings.register_profile("project", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("project")
