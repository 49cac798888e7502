"""The one closed-loop runner and the metric vocabulary: episodes side by side equal the scalar env
episode by episode, an ended episode is masked without disturbing the others, each metric has one
meaning."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import pivot_gym  # noqa: F401  (registers PivotEnv-v0)
from pivot_gym.baselines.agents import make_agent
from pivot_gym.baselines.constant import ConstantForceParams
from pivot_gym.metrics import METRICS, episode_metrics
from pivot_gym.runner import ENV_RATE, no_termination, plant_rate, run
from pivot_gym.spaces import DEFAULT_CONTROL_PERIOD, DEFAULT_SUBSTEPS

SEEDS = [3, 7, 11]
OPTIONS = [{"mu_tors": 0.6e-3}, {"mu_tors": 0.8e-3}, {"mu_tors": 0.95e-3}]


def test_side_by_side_equals_the_scalar_env_episode_by_episode():
    tr = run(lambda info: make_agent("adaptive", info), SEEDS, OPTIONS, env_kwargs={"max_episode_steps": 40})
    assert tr.state.shape == (41, 3, 4) and tr.force.shape == (40, 3)
    for i, (seed, opts) in enumerate(zip(SEEDS, OPTIONS, strict=True)):
        env = gym.make("PivotEnv-v0", max_episode_steps=40)
        obs, info = env.reset(seed=seed, options=opts)
        assert info["theta_0"] == tr.theta_0[i] and info["theta_goal"] == tr.theta_goal[i]
        agent = make_agent("adaptive", info)
        state, start = None, np.array([True])
        np.testing.assert_array_equal(obs, tr.obs[0, i])
        for k in range(40):
            action, state = agent.predict(obs, state, start)
            start[:] = False
            obs, reward, _, _, step_info = env.step(action)
            np.testing.assert_array_equal(obs, tr.obs[k + 1, i])
            np.testing.assert_array_equal(env.unwrapped.plant_state, tr.state[k + 1, i])
            assert reward == tr.reward[k, i] and step_info["force"] == tr.force[k, i]
            np.testing.assert_array_equal(state[0], tr.memory[k + 1, i])


def test_an_ended_episode_is_masked_and_leaves_the_others_alone():
    # Row 0 lets go (0 N: the object falls and is lost within a few steps); row 1 holds it at 30 N.
    def agent(info):
        return make_agent("constant", info, params=ConstantForceParams(np.array([0.0, 30.0])))

    tr = run(agent, [1, 2], env_kwargs={"max_episode_steps": 60})
    assert tr.terminated.tolist() == [True, False]
    n = int(tr.length[0])
    assert n < 60 and tr.length[1] == 60 and tr.t.size == 61
    assert np.all(np.isnan(tr.state[n + 1 :, 0])) and np.all(np.isnan(tr.force[n:, 0]))
    assert not tr.success[n:, 0].any()
    alone = run(lambda info: make_agent("constant", info, params=ConstantForceParams(30.0)), [2])
    np.testing.assert_array_equal(alone.state[:61, 0], tr.state[:, 1])
    ep = tr.episode(0)
    assert ep.state.shape == (n + 1, 1, 4) and not np.isnan(ep.state).any()
    assert episode_metrics(ep, ["terminated", "steps"]) == {"terminated": 1.0, "steps": float(n)}


def test_rates_and_reproduction_settings():
    assert ENV_RATE == {"control_period": DEFAULT_CONTROL_PERIOD, "substeps": DEFAULT_SUBSTEPS}
    episode = {"theta_0": math.radians(27), "theta_goal": 0.0, "mu_tors": 0.643e-3}
    # 15 N from 27 deg drops the object past the 5 deg overshoot limit: without termination it runs on.
    tr = run(
        lambda info: make_agent("constant", info),
        [0],
        [episode],
        env_kwargs={**plant_rate(1e-3), **no_termination(1500)},
    )
    assert tr.plant_dt == 1e-3 and tr.substeps == 1 and tr.length[0] == 1500 and not tr.terminated[0]
    assert episode_metrics(tr.episode(0), ["max_overshoot_deg"])["max_overshoot_deg"] > 80
    with pytest.raises(ValueError, match="external_load"):
        run(lambda info: make_agent("constant", info), [0], external_load=np.zeros((5, 1, 2)), max_steps=10)


def test_each_metric_has_one_meaning():
    tr = run(lambda info: make_agent("model-free", info), [5], [{"mu_tors": 0.7e-3}])
    m = episode_metrics(tr.episode(0), list(METRICS))
    assert m["final_error_deg"] == pytest.approx(abs(m["final_offset_deg"]), rel=1e-12)  # absolute vs signed
    assert m["slip_mm"] == pytest.approx(abs(m["final_y_mm"]), rel=1e-12)
    assert m["final_angle_deg"] == pytest.approx(m["final_offset_deg"] + math.degrees(tr.theta_goal[0]))
    assert 0 <= m["rms_error_deg"] <= m["max_error_deg"] and m["max_overshoot_deg"] >= 0
    units = ("_deg", "_mm", "_N", "_s")
    dimensionless = {"success", "return", "terminated", "steps"}
    for name, metric in METRICS.items():
        assert name.endswith(units) or name in dimensionless, name
        assert metric.doc and metric.label
    with pytest.raises(KeyError, match="final_eror_deg"):
        episode_metrics(tr.episode(0), ["final_eror_deg"])
