"""Shared pytest configuration: hypothesis profiles sized for CI (2 cores, 15 minutes for everything), and a
check that the packages under test are this checkout's."""

import importlib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

ROOT = Path(__file__).resolve().parents[1]

settings.register_profile(
    "ci", max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.register_profile("thorough", max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("ci")


def pytest_configure(config: pytest.Config) -> None:
    # pytest puts this checkout first on sys.path, which gives its dove_ref; but dove_envs lives in envs/ and
    # comes from wherever `pip install -e .` was run: from another checkout, the tests would mix the two.
    for package, folder in (("dove_ref", "dove_ref"), ("dove_envs", "envs")):
        found = Path(importlib.import_module(package).__file__).resolve().parent
        if found != ROOT / folder:
            raise pytest.UsageError(
                f"{package} is imported from {found}, not from this checkout's {ROOT / folder}: "
                f'run `pip install -e ".[test]"` in {ROOT} before its tests'
            )
