"""Issue 10, points 3, 5 and 6: the API checks what it is handed, sizes are bounded before a run starts,
and a value's error names where it came from."""

import numpy as np
import pytest

from snake_mj import limits
from snake_mj.params import ParameterError, SnakeParams, check_int
from snake_mj.scenario import Layer, Scenario
from snake_mj.sim import Simulation
from snake_mj.controllers.path_following import GaitController


# -- SnakeParams and Scenario: numpy numbers are converted, text and bools refused ----------------------
def test_snake_params_convert_numpy_numbers():
    p = SnakeParams(n_links=np.int64(5), link_mass=np.float32(0.25), c_t=np.int32(2), c_n=np.float64(30),
                    mu_t=np.array(0.5))
    assert type(p.n_links) is int and p.n_links == 5
    for name in ("link_mass", "c_t", "c_n", "mu_t"):
        assert type(getattr(p, name)) is float
    assert p.link_mass == pytest.approx(0.25) and p.c_t == 2.0 and p.mu_t == 0.5
    assert SnakeParams(n_links=4.0).n_links == 4          # an integral real is an integer


@pytest.mark.parametrize("field,value", [
    ("c_t", "2"), ("c_n", b"20"), ("link_mass", True), ("n_links", "4"), ("n_links", 4.5),
    ("n_links", float("inf")), ("n_links", np.float64("nan")), ("n_links", np.bool_(True)),
    ("link_inertia", np.array([1.0, 2.0])), ("gravity", None), ("mu_n", complex(1, 0)),
])
def test_snake_params_refuse_what_is_not_a_number(field, value):
    with pytest.raises(ParameterError) as exc:
        SnakeParams(**{field: value})
    assert exc.value.name == field


def test_check_int_bounds():
    assert check_int("k", np.uint8(7), 1, 10) == 7
    with pytest.raises(ParameterError, match="<= 10"):
        check_int("k", 11, 1, 10)


def test_scenario_converts_numpy_and_refuses_text():
    s = Scenario(duration=np.float32(2.0), n_links=np.int64(5), c_n=np.int16(10))
    assert type(s.duration) is float and type(s.n_links) is int and s.params().c_n == 10.0
    with pytest.raises(ParameterError, match="duration"):
        Scenario(duration="2")


# -- limits ------------------------------------------------------------------------------------------
def test_n_links_beyond_the_limit_is_refused_everywhere():
    n = limits.N_LINKS_MAX + 1
    with pytest.raises(ParameterError, match=f"<= {limits.N_LINKS_MAX}"):
        SnakeParams(n_links=n)
    with pytest.raises(ParameterError, match="n_links"):
        Scenario(n_links=n)
    SnakeParams(n_links=limits.N_LINKS_MAX)   # the limit itself is accepted


@pytest.mark.parametrize("values,name", [
    ({"timestep": 1e-300}, "timestep"), ({"timestep": 2.0, "control_period": 2.0, "duration": 4.0}, "timestep"),
    ({"control_period": 20.0, "duration": 40.0}, "control_period"), ({"duration": 1e308}, "duration"),
    ({"duration": 2e7}, "duration"),                       # 2e10 steps > STEPS_MAX
])
def test_scenario_limits(values, name):
    with pytest.raises(ParameterError) as exc:
        Scenario(**values)
    assert exc.value.name == name
    assert "snake_mj.limits" in str(exc.value) or "2^53" in str(exc.value)


def test_simulation_refuses_a_run_whose_samples_do_not_fit(monkeypatch):
    """A run is bounded before it starts: the kept samples of duration 1e6 s at every 1 ms (231 GiB)
    are refused by advance() before any step, and the state is untouched."""
    s = Scenario()
    sim = Simulation(s.params(), s.make_controller(), initial=s.initial_state())
    with pytest.raises(ParameterError, match="fit in memory") as exc:
        sim.advance(1e6)
    assert exc.value.name == "duration" and sim.k == 0 and len(sim.trajectory) == 0
    # the limit is the module's constant: a tiny one refuses a short run too, and a sampled run fits
    monkeypatch.setattr(limits, "SAMPLE_BYTES_MAX", 100 * limits.row_bytes(4))
    with pytest.raises(ParameterError, match="at most 100 samples"):
        sim.advance(0.2)
    sim = Simulation(s.params(), s.make_controller(), initial=s.initial_state(), sample_every=10)
    sim.advance(0.2)
    assert len(sim.trajectory) == 20


def test_sample_memory_limit_follows_the_available_memory(monkeypatch):
    monkeypatch.setattr(limits, "available_memory", lambda: 2**30)
    limit, why = limits.sample_memory_limit()
    assert limit == 2**29 and "available" in why
    monkeypatch.setattr(limits, "available_memory", lambda: None)
    assert limits.sample_memory_limit() == (limits.SAMPLE_BYTES_MAX, "snake_mj.limits.SAMPLE_BYTES_MAX")


def test_simulation_timestep_limits():
    p = SnakeParams()
    with pytest.raises(ParameterError, match="timestep"):
        Simulation(p, GaitController(), timestep=1e-9)
    with pytest.raises(ParameterError, match="control_period"):
        Simulation(p, GaitController(), timestep=1e-3, control_period=11.0)


# -- point 5: merged first, validated once, the source named ------------------------------------------
def _layers(config: dict, flags: dict):
    return [Layer(config, lambda key: f"config run.toml key {key}"),
            Layer(flags, lambda key: f"flag --{key.replace('_', '-')}")]


def test_a_value_replaced_by_a_flag_is_not_validated():
    # the config alone is invalid (negative duration, a part parameter of the replaced law); merged it is not
    s = Scenario.from_layers(_layers({"duration": -1.0, "heading": {"law": "paper", "k_theta_p": -5.0}},
                                     {"duration": 2.0, "heading": "pd"}))
    assert s.duration == 2.0 and s.heading.name == "pd"


def test_a_cross_field_error_names_both_sources():
    with pytest.raises(ParameterError) as exc:
        Scenario.from_layers(_layers({"timestep": 0.002}, {"control_period": 0.003}))
    text = str(exc.value)
    assert "flag --control-period" in text and "timestep from config run.toml key timestep" in text
    with pytest.raises(ParameterError) as exc:
        Scenario.from_layers(_layers({}, {"timestep": 0.002}))
    text = str(exc.value)       # the control period nobody gave is named as the default
    assert "control_period = 0.001" in text and "the default" in text and "flag --timestep" in text


# -- point 6: what simulate is handed ---------------------------------------------------------------------
def test_the_state_handed_to_a_controller_is_read_only():
    """A controller that writes into its observation gets an error and the recorded trajectory stays the
    plant's (before: the recorded joint angles were the controller's writes)."""
    from snake_mj import simulate

    refused = []

    def writer(t, state):
        for name in ("joint_angles", "cm", "cm_velocity", "joint_rates"):
            try:
                getattr(state, name)[0] = 5.0
            except ValueError:
                refused.append(name)
        return np.zeros(3)

    p = SnakeParams()
    got = simulate(p, writer, 0.05, controller_backend="python")
    assert len(refused) == 4 * len(got)       # every call, every array
    ref = simulate(p, lambda t, s: np.zeros(3), 0.05, controller_backend="python")
    np.testing.assert_array_equal(got.table, ref.table)


@pytest.mark.parametrize("built,given,what", [
    ({"timestep": 2e-3}, {}, "timestep"), ({"integrator": "euler"}, {}, "integrator"),
    ({"friction_actuators": True}, {}, "friction"), ({}, {"friction": "actuators"}, "friction"),
    ({"params": SnakeParams(c_n=5.0)}, {}, "friction numeric"), ({"params": SnakeParams(link_mass=0.2)}, {}, "mass"),
])
def test_simulate_refuses_a_model_built_for_other_settings(built, given, what):
    from snake_mj import build_model, simulate

    params = built.pop("params", SnakeParams())
    model = build_model(params, **built)
    with pytest.raises(ParameterError, match="model") as exc:
        simulate(SnakeParams(), GaitController(), 0.01, model=model, **given)
    assert what in str(exc.value)
