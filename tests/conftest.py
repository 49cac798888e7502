"""Test-wide settings: property tests are derandomized so every run (and CI) checks the same
examples; a failure found once is found again."""

from hypothesis import settings

settings.register_profile("pivot-gym", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("pivot-gym")
