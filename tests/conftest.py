import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def random_state(rng, n_links, scale=1.0):
    from snake_mj import SnakeState

    return SnakeState(cm=rng.normal(size=2), heading=rng.uniform(-np.pi, np.pi),
                      joint_angles=rng.uniform(-0.8, 0.8, n_links - 1),
                      cm_velocity=scale * rng.normal(size=2), heading_rate=scale * rng.normal(),
                      joint_rates=scale * rng.normal(size=n_links - 1))
