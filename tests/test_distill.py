"""``pivot-gym distill`` and its parts: the teacher's gripper inversion against the actuator model, the teacher's
true observation against an env without sensors, the action-history input of a loaded policy against the one
the student trained on, a run's files, its determinism, and bad settings refused with exit 2."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from pivot_gym.agents.artifacts import load_trained
from pivot_gym.agents.distill import DistillSettings, Student
from pivot_gym.agents.distill_cli import load_distill_config, main
from pivot_gym.agents.policy_files import sha256
from pivot_gym.agents.teacher import PrivilegedTeacher, invert_gripper, shorten_move, true_observation
from pivot_gym.baselines.privileged import reference_env_kwargs
from pivot_gym.bench.roster import FastPolicy
from pivot_gym.envs.vector import PivotVectorEnv
from pivot_gym.sim2real.presets import HARD_KWARGS

TINY = """PivotEnvHard-v0:
  n_envs: 4
  iterations: 2
  frame_stack: 3
  net_arch: [8, 8]
  grad_steps: 5
  batch_size: 32
  eval_episodes: 3
  env_kwargs: {max_episode_steps: 30}
"""


def _config(tmp_path: Path, text: str = TINY) -> Path:
    path = tmp_path / "distill.yml"
    path.write_text(text)
    return path


def test_the_inverted_command_lands_the_lagged_force_on_the_desired_one():
    """A gripper with lag, gain and offset only: holding the inverted command over one control period applies
    exactly the desired force at its end (the actuator kernel, not the inversion's own formula)."""
    actuator = {"tau": 0.03, "gain": 1.08, "offset": -0.4}
    env = PivotVectorEnv(num_envs=3, actuator=actuator, normalized_action=False)
    env.reset(seed=[1, 2, 3])
    batch = env.task_batch
    limit, substeps = env.config.force_limit, env.config.substeps
    for desired in (np.array([45.0, 42.0, 48.0]), np.array([44.0, 44.0, 46.0]), np.array([40.0, 45.0, 47.0])):
        command = invert_gripper(desired, batch.gripper_force.copy(), batch.act, substeps, limit)
        assert np.all((command > 0.0) & (command < limit))  # reachable in one period: no clipping
        env.step(command[:, None])
        np.testing.assert_allclose(batch.gripper_force, desired, rtol=1e-12, atol=1e-9)
        assert np.all(np.abs(batch.force - desired) > 0.1)  # the period's mean force is not the end's
    # commanding the desired force itself ends the period away from it (the lag, the gain and the offset)
    desired = np.array([36.0, 41.0, 43.0])
    env.step(desired[:, None])
    assert np.all(np.abs(batch.gripper_force - desired) > 0.5)
    # a force the lag cannot reach in one period is asked for with the whole range
    assert np.all(invert_gripper(np.zeros(3), batch.gripper_force, batch.act, substeps, limit) == 0.0)


def test_the_true_observation_is_what_exact_sensors_read():
    """On the hard env (noisy, late camera; no slip sensor) the teacher's observation equals the observation of
    the same episodes in the env without the sensor models, step after step under the same actions."""
    n, seeds = 4, [11, 12, 13, 14]
    noisy = PivotVectorEnv(num_envs=n, **copy.deepcopy(HARD_KWARGS))
    exact = PivotVectorEnv(
        num_envs=n, **{**reference_env_kwargs(copy.deepcopy(HARD_KWARGS)), "actuator": HARD_KWARGS["actuator"]}
    )
    obs_noisy, _ = noisy.reset(seed=seeds)
    obs_exact, _ = exact.reset(seed=seeds)
    rng = np.random.default_rng(0)
    for _ in range(25):
        np.testing.assert_allclose(true_observation(noisy, obs_noisy), obs_exact, rtol=1e-6, atol=1e-6)  # float32
        assert not np.allclose(obs_noisy[:, 0], obs_exact[:, 0])  # the camera's reading is not the angle
        action = rng.uniform(-0.2, 0.6, (n, 1))
        obs_noisy, *_ = noisy.step(action)
        obs_exact, *_ = exact.step(action)


def test_the_teacher_passes_hard_episodes_through_the_hard_gripper():
    env = PivotVectorEnv(num_envs=8, **copy.deepcopy(HARD_KWARGS))
    obs, info = env.reset(seed=list(range(300, 308)))
    teacher = PrivilegedTeacher(env, info)
    start, ended, success = np.ones(8, bool), np.zeros(8, bool), np.zeros(8, bool)
    while not ended.all():
        obs, _, term, trunc, step_info = env.step(teacher.actions(obs, start)[:, None])
        start[:] = False
        done = (term | trunc) & ~ended
        success[done] = step_info["is_success"][done]
        ended |= term | trunc
    assert success.all()


def test_a_shortened_move_scales_the_goal_and_the_reference_towards_the_start():
    from pivot_gym.spaces import N_OBS, OBS_ALPHA_REF, OBS_OMEGA_REF, OBS_THETA_GOAL, OBS_THETA_REF

    obs = np.arange(2 * N_OBS, dtype=np.float64).reshape(2, N_OBS)
    obs[:, [OBS_THETA_REF, OBS_OMEGA_REF, OBS_ALPHA_REF, OBS_THETA_GOAL]] = [[0.75, -0.2, -1.0, 0.5]] * 2
    out = shorten_move(obs, np.array([1.0, 1.0]), 0.1)  # a 0.5 rad move, 0.1 rad shorter: scale 0.8
    picked = out[0, [OBS_THETA_REF, OBS_OMEGA_REF, OBS_ALPHA_REF, OBS_THETA_GOAL]]
    np.testing.assert_allclose(picked, [0.8, -0.16, -0.8, 0.6], rtol=1e-14)
    others = [j for j in range(N_OBS) if j not in (OBS_THETA_REF, OBS_OMEGA_REF, OBS_ALPHA_REF, OBS_THETA_GOAL)]
    np.testing.assert_array_equal(out[:, others], obs[:, others])
    still = shorten_move(obs, np.array([1.0, 1.0]), 0.6)  # a margin longer than the move: no move at all
    np.testing.assert_allclose(still[0, [OBS_THETA_REF, OBS_OMEGA_REF, OBS_THETA_GOAL]], [1.0, 0.0, 1.0])
    np.testing.assert_array_equal(shorten_move(obs, np.array([1.0, 1.0]), 0.0), obs)


def test_a_teacher_with_a_margin_stops_that_far_short_of_the_goal():
    """On the hard env (its slow gripper inverted) the teacher without a margin ends within 0.1 deg of each goal;
    with a 0.6 deg margin it ends 0.6 deg short of it (on the start's side), still a success (1 deg tolerance)."""
    from pivot_gym.task.kernels import E_GOAL, E_THETA0

    ends = {}
    for margin_deg in (0.0, 0.6):
        env = PivotVectorEnv(num_envs=6, **copy.deepcopy(HARD_KWARGS))
        obs, info = env.reset(seed=list(range(400, 406)))
        theta_0, goal = env.task_batch.episode[:, E_THETA0].copy(), env.task_batch.episode[:, E_GOAL].copy()
        teacher = PrivilegedTeacher(env, info, np.radians(margin_deg))
        start = np.ones(6, bool)
        for _ in range(env.max_episode_steps - 1):  # up to the last step (the time limit's, which resets)
            obs, _, term, trunc, _ = env.step(teacher.actions(obs, start)[:, None])
            start[:] = False
            assert not (term | trunc).any()
        ends[margin_deg] = np.degrees((env.plant_state[:, 0] - goal) * np.sign(theta_0 - goal))
        *_, trunc, step_info = env.step(teacher.actions(obs, start)[:, None])
        assert trunc.all() and step_info["is_success"].all()
    np.testing.assert_allclose(ends[0.0], 0.0, atol=0.1)
    np.testing.assert_allclose(ends[0.6], 0.6, atol=0.1)


def test_a_loaded_policy_sees_the_input_it_was_trained_on(tmp_path):
    """The benchmark's loader builds each step's input from the observation and the previous action exactly as
    the distillation's rollouts do: the same actions on the same episode, step by step."""
    out = tmp_path / "run"
    assert main(["--config", str(_config(tmp_path)), "--out", str(out), "--seed", "4", "--no-progress"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["frame_stack"] == 3 and manifest["action_history"] is True and manifest["algo"] == "ppo"
    agent = load_trained(out)
    s = load_distill_config(_config(tmp_path))
    student = Student(s, 10, PivotVectorEnv(num_envs=1, **copy.deepcopy(HARD_KWARGS)).single_action_space, 0)
    student.model.policy.load_state_dict(
        agent.model.state_dict() if hasattr(agent.model, "state_dict") else agent.model.policy.state_dict()
    )
    student.mean, student.var = agent.obs_mean, agent.obs_var
    env = PivotVectorEnv(num_envs=2, max_episode_steps=30, **copy.deepcopy(HARD_KWARGS))
    obs, _ = env.reset(seed=[5, 6])
    stack = np.zeros((2, 3, 11), np.float32)
    previous, state, start = np.zeros(2), None, np.ones(2, bool)
    low, high = env.single_action_space.low, env.single_action_space.high
    fast, fast_state = FastPolicy(agent), None  # the benchmark's path: the same actions
    for _ in range(12):
        stack = np.roll(stack, -1, axis=1)
        stack[:, -1] = student.normalize(np.concatenate([obs, previous[:, None]], axis=1))
        expected = student.act(stack.reshape(2, -1), low, high)
        action, state = agent.predict(obs, state, start, deterministic=True)
        fast_action, fast_state = fast.predict(obs, fast_state, start, deterministic=True)
        np.testing.assert_allclose(action, expected, rtol=0, atol=1e-6)
        np.testing.assert_array_equal(fast_action, action)
        start[:] = False
        previous = np.asarray(action, np.float64)[:, 0]
        obs, *_ = env.step(action)


def test_a_run_is_deterministic_and_says_what_it_did(tmp_path):
    cfg = _config(tmp_path)
    for name in ("a", "b"):
        assert main(["--config", str(cfg), "--out", str(tmp_path / name), "--seed", "2", "--no-progress"]) == 0
    assert sha256(tmp_path / "a" / "policy.pt") == sha256(tmp_path / "b" / "policy.pt")
    info = json.loads((tmp_path / "a" / "train_info.json").read_text())
    assert info["method"] == "dagger" and info["seed"] == 2 and len(info["iterations"]) == 2
    assert [row["teacher_share"] for row in info["iterations"]] == [1.0, 0.5]
    assert info["kept_iteration"] in (0, 1) and info["settings"]["frame_stack"] == 3
    assert info["iterations"][1]["samples"] > info["iterations"][0]["samples"] > 0


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("n_envs", "0", "n_envs must be a whole number in [1, 100000], got 0"),
        ("beta_decay", "1.5", "beta_decay must be a number in [0, 1], got 1.5"),
        ("net_arch", "[8, 0]", "net_arch must be a list of layer widths in [1, 4096], got [8, 0]"),
        ("lr_decay", "1", "lr_decay must be true or false, got 1"),
        ("teacher_margin_deg", "6", "teacher_margin_deg must be a number in [0, 5], got 6"),
        ("teacher_margin_deg", "[0.5]", "teacher_margin_deg must be a number, or a list of one number per env of "),
        ("teacher_margin_deg", "'0.5'", "teacher_margin_deg must be a number in [0, 5], got '0.5'"),
        ("teacher", "oracle", "unknown key(s) ['teacher']"),
        ("env_mix", "[{}, {}, {}]", "n_envs = 4 must be a multiple of the 3 envs of env_mix"),
        ("env_mix", "[{move_time: -1.0}]", "env_mix[0]: "),
        ("env_kwargs", "{mass: 3}", "env_kwargs: "),
    ],
)
def test_a_bad_setting_exits_2_naming_it_before_anything_is_written(tmp_path, capsys, key, value, message):
    lines = [line for line in TINY.splitlines() if not line.startswith(f"  {key}:")]
    cfg = _config(tmp_path, "\n".join([*lines, f"  {key}: {value}", ""]))
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        main(["--config", str(cfg), "--out", str(out)])
    assert exc.value.code == 2 and message in capsys.readouterr().err
    assert not out.exists()


def test_a_folder_holding_a_users_files_is_refused_and_left_alone(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit) as exc:
        main(["--config", str(_config(tmp_path)), "--out", str(out), "--overwrite"])
    assert exc.value.code == 2 and (out / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_only_a_pivot_env_can_be_distilled(tmp_path):
    from pivot_gym.agents.config_schema import ConfigError

    with pytest.raises(ConfigError, match="'PivotMujoco-v0' is not a PivotEnv id"):
        load_distill_config(_config(tmp_path, TINY.replace("PivotEnvHard-v0", "PivotMujoco-v0")), "PivotMujoco-v0")
    assert DistillSettings().env_id == "PivotEnvHard-v0"


def test_a_mix_of_envs_shares_the_episodes(tmp_path, monkeypatch):
    """env_mix: each env of the mix gets its share of the episodes (here the hard gripper and an ideal one, whose
    teacher then applies the law's force as it is)."""
    from pivot_gym.agents import distill

    seen: list[tuple[int, bool]] = []
    rollout = distill._rollout

    def spy(env, seeds, student, beta, rng, margin):
        seen.append((len(seeds), env.config.actuator_config.is_ideal))
        return rollout(env, seeds, student, beta, rng, margin)

    monkeypatch.setattr(distill, "_rollout", spy)
    text = TINY.replace("  iterations: 2\n", "  iterations: 1\n").replace("eval_episodes: 3", "eval_episodes: 2")
    cfg = _config(tmp_path, text + "  env_mix: [{}, {actuator: {}}]\n")
    assert main(["--config", str(cfg), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    # the statistics pass, the iteration, its evaluation: each over both envs, their share of the episodes
    assert seen == [(2, False), (2, True), (2, False), (2, True), (1, False), (1, True)]
    info = json.loads((tmp_path / "run" / "train_info.json").read_text())
    assert info["settings"]["env_mix"] == [{}, {"actuator": {}}]


def test_each_env_of_the_mix_gets_its_own_teacher_margin(tmp_path, monkeypatch):
    """teacher_margin_deg as a list: the teacher of env j aims entry j short of each goal (the statistics pass and
    the iterations), the evaluation runs the student alone without one; a list of another length exits 2."""
    from pivot_gym.agents import distill

    seen: list[tuple[bool, float]] = []
    rollout = distill._rollout

    def spy(env, seeds, student, beta, rng, margin):
        seen.append((env.config.actuator_config.is_ideal, round(float(np.degrees(margin)), 9)))
        return rollout(env, seeds, student, beta, rng, margin)

    monkeypatch.setattr(distill, "_rollout", spy)
    text = TINY.replace("  iterations: 2\n", "  iterations: 1\n").replace("eval_episodes: 3", "eval_episodes: 2")
    mix = "  env_mix: [{}, {actuator: {}}]\n"
    cfg = _config(tmp_path, text + mix + "  teacher_margin_deg: [0.0, 0.7]\n")
    assert main(["--config", str(cfg), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    assert seen == [(False, 0.0), (True, 0.7), (False, 0.0), (True, 0.7), (False, 0.0), (True, 0.0)]
    info = json.loads((tmp_path / "run" / "train_info.json").read_text())
    assert info["settings"]["teacher_margin_deg"] == [0.0, 0.7]
    with pytest.raises(ValueError, match="3 entries for the 2 envs"):
        distill.teacher_margins(DistillSettings(env_mix=({}, {}), teacher_margin_deg=(0.1, 0.2, 0.3)))
    three = _config(tmp_path, text + mix + "  teacher_margin_deg: [0.1, 0.2, 0.3]\n")
    with pytest.raises(SystemExit) as exc:
        main(["--config", str(three), "--out", str(tmp_path / "other")])
    assert exc.value.code == 2 and not (tmp_path / "other").exists()


class _Recorder:
    """An optimizer stand-in that records the learning rate of each step."""

    def __init__(self, lr: float) -> None:
        self.param_groups = [{"lr": lr}]
        self.rates: list[float] = []

    def zero_grad(self) -> None:
        pass

    def step(self) -> None:
        self.rates.append(self.param_groups[0]["lr"])


@pytest.mark.parametrize("decay", [False, True])
def test_an_iterations_fit_decays_its_learning_rate_to_zero_when_asked(decay):
    """lr_decay: each iteration's grad_steps run from learning_rate linearly towards 0, the next iteration starts
    at learning_rate again; without it every step uses learning_rate."""
    import gymnasium as gym
    import torch

    from pivot_gym.agents.distill import _fit

    s = DistillSettings(frame_stack=2, net_arch=(4,), grad_steps=4, batch_size=8, learning_rate=0.02, lr_decay=decay)
    student = Student(s, 3, gym.spaces.Box(-1.0, 1.0, (1,), np.float32), seed=0)
    x, y = np.zeros((16, 8), np.float32), np.zeros(16, np.float32)
    optimizer = _Recorder(s.learning_rate)
    for _ in range(2):
        _fit(student, x, y, s, optimizer, torch.Generator().manual_seed(0))
    once = [0.02, 0.015, 0.01, 0.005] if decay else [0.02] * 4
    assert optimizer.rates == pytest.approx(once * 2)
