"""Shared test setup: Hypothesis profiles, and a working directory of its own for every test.

Hypothesis (issue 23 item 6): the README's test command (and so CI) runs the ``ci`` profile, 1000
examples a property, derandomized (the same examples on every machine and run, so a failure in
CI is a failure here) with the failing example's reproduction blob printed. ``HYPOTHESIS_PROFILE
=quick`` (60 examples) for an edit-test loop; ``HYPOTHESIS_PROFILE=explore`` draws new random
examples every run (10 000 a property; ``--hypothesis-seed N`` repeats a run), and a failure
prints the example and its ``@reproduce_failure`` blob.
"""

import os

import pytest
from hypothesis import HealthCheck, settings

_BASE = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow], print_blob=True)
settings.register_profile("ci", _BASE, derandomize=True, max_examples=1000)
settings.register_profile("quick", _BASE, derandomize=True, max_examples=60)
settings.register_profile("explore", _BASE, derandomize=False, max_examples=10_000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(autouse=True)
def _run_in_a_temporary_directory(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every test runs in a working directory of its own: a command that writes where it is run
    (``fly``'s default ``logs/DATE/TIME/``, ``demo``'s ``out/demo``) writes there, never into
    the checkout."""
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))
