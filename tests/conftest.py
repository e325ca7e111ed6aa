"""Shared test setup: Hypothesis profiles, the workers' groups, and a working directory of its own
for every test.

Two workers (pyproject's ``-n 2 --dist loadgroup``): every test that runs a real autopilot (PX4
SIH, ArduCopter SITL: free-running, on their own clocks) or loads every core on purpose (the
``load`` tests' hogs) is in one group, ``realtime``, which one worker runs test after test, so
that no hog ever runs while a real autopilot flies and no two real autopilots fly at once (their
instance numbers and ports stay the folder's own). Everything else (lockstep flights, the mock,
unit, property, replay) runs on the other worker meanwhile; it was made to pass with both cores
busy (issue 24). ``-n 0`` runs the suite in one process, as before.

Hypothesis (issue 23 item 6): the README's test command (and so CI) runs the ``ci`` profile, 1000
examples a property, derandomized (the same examples on every machine and run, so a failure in
CI is a failure here) with the failing example's reproduction blob printed. ``HYPOTHESIS_PROFILE
=quick`` (60 examples) for an edit-test loop; ``HYPOTHESIS_PROFILE=explore`` draws new random
examples every run (10 000 a property; ``--hypothesis-seed N`` repeats a run), and a failure
prints the example and its ``@reproduce_failure`` blob.
"""

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

_BASE = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow], print_blob=True)
settings.register_profile("ci", _BASE, derandomize=True, max_examples=1000)
settings.register_profile("quick", _BASE, derandomize=True, max_examples=60)
settings.register_profile("explore", _BASE, derandomize=False, max_examples=10_000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

#: the markers of the tests that run in the one ``realtime`` group (module docstring)
REALTIME_MARKERS = ("px4", "ardupilot", "load")


#: the folders whose tests fly real autopilots, marked or not
REALTIME_FOLDERS = ("px4", "ardupilot")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Put the real-autopilot and load tests in the ``realtime`` xdist group (module docstring):
    by marker, and by folder (a PX4 test that forgot its marker flew beside the PX4 flights on
    the other worker once, and a route there lost its estimate)."""
    here = Path(__file__).parent
    for item in items:
        folder = Path(item.path).relative_to(here).parts[0] if here in item.path.parents else ""
        if folder in REALTIME_FOLDERS or any(
            item.get_closest_marker(m) is not None for m in REALTIME_MARKERS
        ):
            item.add_marker(pytest.mark.xdist_group("realtime"))


@pytest.fixture(autouse=True)
def _run_in_a_temporary_directory(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every test runs in a working directory of its own: a command that writes where it is run
    (``fly``'s default ``logs/DATE/TIME/``, ``demo``'s ``out/demo``) writes there, never into
    the checkout."""
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))
