import numpy as np
import pytest


def pytest_configure(config):
    config.addinivalue_line("markers", "processes: starts processes and signals them or waits on them (waits on "
                            "events, tests/waiting.py); `scripts/loaded_tests.sh -m processes` runs them with "
                            "the cores kept busy")


def pytest_collection_modifyitems(config, items):
    """A test marked ``processes`` waits on events of other processes with generous bounds
    (tests/waiting.py): it gets a timeout to match instead of the suite's 300 s, unless it sets its own."""
    from tests.waiting import PROCESS_TEST_TIMEOUT_S

    for item in items:
        if item.get_closest_marker("processes") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(PROCESS_TEST_TIMEOUT_S))


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def random_state(rng, n_links, scale=1.0):
    from snake_mj import SnakeState

    return SnakeState(cm=rng.normal(size=2), heading=rng.uniform(-np.pi, np.pi),
                      joint_angles=rng.uniform(-0.8, 0.8, n_links - 1),
                      cm_velocity=scale * rng.normal(size=2), heading_rate=scale * rng.normal(),
                      joint_rates=scale * rng.normal(size=n_links - 1))
