"""Shared fixtures. Template meshes are cached per session: they are immutable values."""

from __future__ import annotations

import pytest

from shared.templates import beam, lv_ellipsoid, sphere_shell


@pytest.fixture(scope="session")
def lv_mesh():
    return lv_ellipsoid()


@pytest.fixture(scope="session")
def sphere_mesh():
    return sphere_shell()


@pytest.fixture(scope="session")
def octant_mesh():
    return sphere_shell(octant=True)


@pytest.fixture(scope="session")
def beam_mesh():
    return beam(nx=4, ny=2, nz=1)


# The per-test limit (pyproject.toml, pytest-timeout) is sized for the default suite; a benchmark
# (a full reproduction, a mesh-refinement study) may run for an hour on the shared machine, so it
# gets three hours unless it sets its own @pytest.mark.timeout.
BENCHMARK_TIMEOUT_S = 3 * 3600


def pytest_collection_modifyitems(config, items):
    if not config.pluginmanager.hasplugin("timeout"):  # pytest-timeout absent or disabled
        return
    for item in items:
        if item.get_closest_marker("benchmark") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(BENCHMARK_TIMEOUT_S))
