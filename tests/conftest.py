"""Shared test setup: deterministic hypothesis runs (the same examples locally and in CI)."""

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "deterministic",
    derandomize=True,
    deadline=None,
    max_examples=60,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("deterministic")


@pytest.fixture(autouse=True)
def _run_in_a_temporary_directory(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every test runs in a working directory of its own: a command that writes where it is run
    (``fly``'s default ``logs/DATE/TIME/``, ``demo``'s ``out/demo``) writes there, never into
    the checkout."""
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))
