"""Test-suite settings: under CI (the CI environment variable), hypothesis
draws its examples deterministically, so a run's verdict does not depend on
the random draw; locally it explores new examples every run."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
