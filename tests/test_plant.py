"""Property and regression tests of the two plants (thesis sections 3.1-3.2, DESIGN.md)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pivot_gym.contact import limit_surface_friction
from pivot_gym.params import THESIS_TABLE_3_1, ContactParams, ObjectParams, PlantParams
from pivot_gym.plant import MODELS, kinetic_energy, step
from pivot_gym.units import DEG

P = THESIS_TABLE_3_1

finite = {"allow_nan": False, "allow_infinity": False}
plant_params = st.builds(
    lambda m, l_c, inertia, mu, mu_tors, gamma, g: PlantParams(
        ObjectParams(m, l_c, inertia, g), ContactParams(mu, mu_tors, gamma)
    ),
    m=st.floats(1e-3, 5.0),
    l_c=st.floats(0.0, 0.5),
    inertia=st.floats(1e-6, 1e-1),
    mu=st.one_of(st.floats(0.05, 1.5), st.just(0.0)),
    mu_tors=st.one_of(st.floats(1e-5, 5e-3), st.just(0.0)),
    gamma=st.floats(0.0, 1.0 / 3.0),
    g=st.sampled_from([9.81, 0.0, 3.7]),
)
states = st.tuples(
    st.floats(-math.pi, math.pi), st.floats(-0.1, 0.1), st.floats(-20.0, 20.0), st.floats(-2.0, 2.0)
).map(np.array)
forces = st.one_of(st.floats(0.0, 200.0), st.sampled_from([0.0, 5e-324, 1e-300, 1e-12, 1e6, 1e12]))
dts = st.floats(1e-6, 2e-2)
models = st.sampled_from(MODELS)


def _sq_ratio(num: float, den: float) -> float:
    """(num/den)^2 with 0/0 = 0 and x/0 = inf."""
    if num == 0:
        return 0.0
    return math.inf if den == 0 else float(num / den) ** 2


def _surface_ratio(params: PlantParams, friction: np.ndarray, fn: float) -> float:
    """(F_y / 2 f_t,max)^2 + (T / 2 tau_max)^2 for the total friction of both fingers."""
    f_cap = 2 * params.contact.force_capacity(fn)
    t_cap = 2 * params.contact.torque_capacity(fn)
    return _sq_ratio(friction[0], f_cap) + _sq_ratio(friction[1], t_cap)


@settings(max_examples=300, deadline=None)
@given(params=plant_params, state=states, fn=st.floats(1e-3, 200.0), dt=dts)
def test_combined_friction_lies_on_or_inside_the_doubled_limit_surface(params, state, fn, dt):
    res = step(params, state, fn, dt)
    ratio = _surface_ratio(params, res.friction, fn)
    assert ratio <= 1.0 + 1e-9
    if np.any(res.state[2:] != 0.0) and params.contact.mu > 0 and params.contact.mu_tors > 0:
        # Sliding: the friction sits on the surface and is the maximal-dissipation force of
        # eq. (2.12) at the end-of-step velocity (twice, for two fingers).
        assert ratio == pytest.approx(1.0, abs=1e-9)
        f_cap, t_cap = params.contact.force_capacity(fn), params.contact.torque_capacity(fn)
        expected = 2 * np.array(limit_surface_friction(res.state[3], res.state[2], f_cap, t_cap))
        np.testing.assert_allclose(res.friction, expected, rtol=1e-7, atol=1e-12 * (f_cap + t_cap))


@settings(max_examples=300, deadline=None)
@given(params=plant_params, state=states, fn=st.floats(1e-3, 200.0), dt=dts)
def test_rotational_friction_respects_the_limit_surface_capacity(params, state, fn, dt):
    res = step(params, state, fn, dt, model="rotational")
    # Rotation is a 1-D Coulomb law with capacity 2 tau_max |cos(arctan(f'/tau'))| <= 2 tau_max.
    assert abs(res.friction[1]) <= 2 * params.contact.torque_capacity(fn) * (1 + 1e-9) + 1e-300


@settings(max_examples=300, deadline=None)
@given(
    params=plant_params,
    theta=st.floats(-math.pi, math.pi),
    fn=st.floats(1e-3, 500.0),
    dt=dts,
    model=models,
    f_ext=st.floats(-5, 5),
    tau_ext=st.floats(-0.5, 0.5),
)
def test_resting_object_under_a_load_inside_the_surface_stays_at_rest(params, theta, fn, dt, model, f_ext, tau_ext):
    o, c = params.obj, params.contact
    f_load = -o.mass * o.gravity + f_ext
    tau_load = -o.mass * o.gravity * o.l_center * math.cos(theta) + tau_ext
    inside = _sq_ratio(f_load, 2 * c.force_capacity(fn)) + _sq_ratio(tau_load, 2 * c.torque_capacity(fn))
    state = np.array([theta, 1e-4, 0.0, 0.0])
    res = step(params, state, fn, dt, f_ext, tau_ext, model=model, substeps=3)
    if inside <= 1.0 - 1e-9:
        np.testing.assert_array_equal(res.state, state)
        # The grasp holds exactly the load: friction = -load.
        np.testing.assert_allclose(res.friction, [-f_load, -tau_load], rtol=1e-9, atol=1e-15)
    elif inside > 1.0 + 1e-6 and model == "combined":
        # Outside the surface the object starts to slide within one step (several steps may
        # bring it to rest again elsewhere).
        assert np.any(step(params, state, fn, dt, f_ext, tau_ext, model=model).state[2:] != 0.0)


@settings(max_examples=300, deadline=None)
@given(params=plant_params, state=states, fn=forces, dt=dts, model=models)
def test_friction_never_adds_kinetic_energy_without_external_input(params, state, fn, dt, model):
    weightless = params.replace(gravity=0.0)
    res = step(weightless, state, fn, dt, model=model)
    ke0 = kinetic_energy(weightless, state)
    ke1 = kinetic_energy(weightless, res.state)
    if model == "combined":
        assert ke1 <= ke0 * (1 + 1e-12) + 1e-300
    else:
        # The rotational model's region-A slip velocity is kinematic (eq. 3.20, the thesis's
        # heuristic), so the energy statement holds for its dynamic degree of freedom.
        assert (
            0.5 * params.obj.inertia * res.state[2] ** 2
            <= 0.5 * params.obj.inertia * state[2] ** 2 * (1 + 1e-12) + 1e-300
        )


@settings(max_examples=300, deadline=None)
@given(params=plant_params, state=states, fn=forces, dt=dts)
def test_friction_power_is_never_positive_under_gravity(params, state, fn, dt):
    # With gravity the energy can grow, but the friction impulse never does positive work on
    # the end-of-step velocity: F . v+ <= 0 (maximal dissipation).
    res = step(params, state, fn, dt)
    power = res.friction[0] * res.state[3] + res.friction[1] * res.state[2]
    assert power <= 1e-12 * (abs(res.friction[0]) + abs(res.friction[1]) + 1e-300)


@settings(max_examples=200, deadline=None)
@given(params=plant_params, state=states, dt=dts, model=models)
def test_zero_normal_force_is_free_fall(params, state, dt, model):
    o = params.obj
    res = step(params, state, 0.0, dt, model=model)
    w = state[2] - dt * o.gravity * o.l_center * math.cos(state[0]) * o.mass / o.inertia
    vy = state[3] - dt * o.gravity
    np.testing.assert_allclose(res.state, [state[0] + dt * w, state[1] + dt * vy, w, vy], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(res.friction, [0.0, 0.0])


@settings(max_examples=400, deadline=None)
@given(
    params=plant_params,
    state=states,
    fn=forces,
    dt=dts,
    model=models,
    f_ext=st.floats(-1e3, 1e3),
    tau_ext=st.floats(-1e2, 1e2),
)
def test_any_finite_input_gives_a_finite_state(params, state, fn, dt, model, f_ext, tau_ext):
    res = step(params, state, fn, dt, f_ext, tau_ext, model=model, substeps=4)
    assert np.all(np.isfinite(res.state)) and np.all(np.isfinite(res.friction))


@pytest.mark.parametrize("fn", [0.0, 5e-324, 1e-300, 1e-30, 1e-8, 1e8, 1e30, 1e150])
@pytest.mark.parametrize("model", MODELS)
def test_extreme_normal_forces_stay_finite(fn, model):
    for state in ([0.3, 0.0, 0.0, 0.0], [0.3, 0.0, -5.0, -0.5], [-1.5, 0.0, 1e-9, 0.0]):
        res = step(P, np.array(state), fn, 1e-3, model=model, substeps=10)
        assert np.all(np.isfinite(res.state)), (fn, state, res.state)


def test_batched_kernel_equals_the_scalar_kernel_on_1000_random_cases():
    rng = np.random.default_rng(1234)
    n = 1000
    params = [
        P.replace(
            mass=rng.uniform(0.01, 1),
            inertia=rng.uniform(1e-5, 1e-2),
            mu=rng.uniform(0.1, 1),
            mu_tors=rng.uniform(1e-4, 2e-3),
            gamma=rng.uniform(0, 1 / 3),
            l_center=rng.uniform(0, 0.3),
        )
        for _ in range(n)
    ]
    state = np.column_stack(
        [rng.uniform(-3, 3, n), rng.uniform(-1e-3, 1e-3, n), rng.normal(0, 3, n), rng.normal(0, 0.1, n)]
    )
    state[: n // 4, 2:] = 0.0  # a quarter starts at rest
    fn = rng.uniform(0, 60, n)
    f_ext, tau_ext = rng.normal(0, 1, n), rng.normal(0, 0.05, n)
    for model in MODELS:
        batched = step(params, state, fn, 1e-3, f_ext, tau_ext, model=model, substeps=7)
        for i in range(n):
            single = step(params[i], state[i], fn[i], 1e-3, f_ext[i], tau_ext[i], model=model, substeps=7)
            np.testing.assert_allclose(batched.state[i], single.state, rtol=0, atol=1e-12)
            np.testing.assert_allclose(batched.friction[i], single.friction, rtol=0, atol=1e-12)


def test_step_is_pure_and_deterministic():
    state = np.array([27 * DEG, 0.0, 0.0, 0.0])
    before = state.copy()
    a = step(P, state, 15.0, 1e-3, substeps=500)
    b = step(P, state, 15.0, 1e-3, substeps=500)
    np.testing.assert_array_equal(state, before)
    np.testing.assert_array_equal(a.state, b.state)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"normal_force": math.nan}, "normal_force"),
        ({"normal_force": -1.0}, "normal_force"),
        ({"normal_force": np.array([1.0, 2.0])}, "normal_force"),
        ({"state": np.zeros(3)}, "state"),
        ({"state": np.zeros((2, 5))}, "state"),
        ({"state": np.array([0.0, math.inf, 0.0, 0.0])}, "state"),
        ({"dt": 0.0}, "dt"),
        ({"dt": math.nan}, "dt"),
        ({"external_torque": math.nan}, "external_torque"),
        ({"model": "elastoplastic"}, "model"),
        ({"substeps": 0}, "substeps"),
        ({"params": np.zeros((1, 6))}, "params"),
    ],
)
def test_bad_inputs_raise_naming_the_problem(kwargs, message):
    args = {"params": P, "state": np.zeros(4), "normal_force": 10.0, "dt": 1e-3}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        step(**args)
