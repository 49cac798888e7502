"""The early stop on success (``StopAtSuccess``): it ends training at the evaluation that completes its rule, the
run's files say where and why, it is deterministic, resuming a stopped run trains nothing, an explicit
``--timesteps`` turns it off, and a bad setting is refused naming the value and its limit."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from pivot_gym.agents import callbacks
from pivot_gym.agents.config import ConfigError, load_train_config
from pivot_gym.agents.policy_files import sha256
from pivot_gym.agents.run_folder import config_record
from pivot_gym.agents.stopping import SuccessRule
from pivot_gym.agents.train import TrainSettings, main, train

STOP = "pivot_gym.agents.callbacks.StopAtSuccess"
# A tiny PPO (2 envs, 64-step rollouts) whose stop evaluates every 128 steps on 2 short episodes.
BASE = """PivotEnv-v0:
  n_envs: 2
  n_timesteps: 4096
  policy: MlpPolicy
  normalize: true
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: {net_arch: [16, 16]}
  env_kwargs: {max_episode_steps: 25}
"""
RULE = "{success: 0.9, evaluations: 2, episodes: 2, every: 128}"


def _config(tmp_path: Path, rule: str = RULE) -> Path:
    path = tmp_path / "stop.yml"
    path.write_text(BASE + f"  callback:\n    - {STOP}: {rule}\n")
    return path


@pytest.fixture()
def scripted(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[float]]:
    """The stop's evaluations return these success rates in turn (then 0); the steps they ran at are recorded."""
    rates = [0.0, 1.0, 0.5, 1.0, 0.95, 1.0]
    calls: list[float] = []

    def success_rate(model, env, seed):
        calls.append(model.num_timesteps)
        return rates[len(calls) - 1] if len(calls) <= len(rates) else 0.0

    monkeypatch.setattr(callbacks, "success_rate", success_rate)
    yield calls


def _train(path: Path, out: Path, **kw) -> dict:
    kw = {"seed": 0, "eval_freq": 0, "checkpoint_freq": 0, "progress_bar": False, **kw}
    return train(load_train_config("ppo", path), TrainSettings(out, **kw))


def test_the_rule_stops_at_the_evaluation_that_completes_its_streak():
    rule = SuccessRule(success=0.95, evaluations=2, episodes=50, every=20_000)
    rates = [0.0, 0.96, 0.9, 0.96, 0.94, 0.98, 1.0, 1.0]
    decisions = [rule.stops(rates[: k + 1]) for k in range(len(rates))]
    assert decisions.index(True) == 6  # 0.98 then 1.0: the first two in a row at or above 0.95
    assert rule.streak(rates) == 3 and not rule.stops([0.95])
    assert SuccessRule(success=1.0, evaluations=1).stops([1.0]) and not SuccessRule(success=1.0).stops([0.99, 1.0])
    assert "0.98, 1.00 >= 0.95 in 2 consecutive evaluations of 50" in rule.reason(rates[:7])


def test_training_stops_at_that_evaluation_and_says_so(tmp_path, scripted):
    out = tmp_path / "run"
    info = _train(_config(tmp_path), out, eval_freq=256, eval_episodes=2)
    # rates 0, 1, 0.5, 1, 0.95: the fifth evaluation (step 640) completes two in a row >= 0.9
    assert scripted == [128, 256, 384, 512, 640]
    assert info["status"] == "completed" and info["timesteps_done"] == 640
    on_disk = json.loads((out / "train_info.json").read_text())
    record = on_disk["stop_at_success"]
    assert record["stopped_at"] == 640 and record["history"] == [
        [128, 0.0],
        [256, 1.0],
        [384, 0.5],
        [512, 1.0],
        [640, 0.95],
    ]
    assert "1.00, 0.95 >= 0.9 in 2 consecutive evaluations of 2" in record["reason"]
    assert {k: record[k] for k in ("success", "evaluations", "episodes", "every")} == {
        "success": 0.9,
        "evaluations": 2,
        "episodes": 2,
        "every": 128,
    }
    assert json.loads((out / "manifest.json").read_text())["num_timesteps"] == 640  # the final save is the stop's


def test_by_default_the_stops_evaluations_are_the_runs_and_write_the_best_files(tmp_path, scripted):
    """eval_freq None with the stop on: no periodic evaluation beside the stop's (it cost a sixth of the default
    command), and the best_* files are the policy of the stop's best evaluation (ties: the later one)."""
    out = tmp_path / "run"
    info = _train(_config(tmp_path), out, eval_freq=None)
    assert scripted == [128, 256, 384, 512, 640] and info["timesteps_done"] == 640
    assert not (out / "eval").exists()  # SB3's EvalCallback writes its log there
    best = json.loads((out / "best_manifest.json").read_text())
    assert best["num_timesteps"] == 512  # rates 0, 1, 0.5, 1, 0.95: the second 1.0
    assert set(best["files"]) >= {"best_policy.pt", "best_normalization.json", "best_model.zip"}


def test_the_default_evaluation_frequency_depends_on_whether_the_stop_runs(tmp_path):
    cfg = load_train_config("ppo", _config(tmp_path))
    plain = tmp_path / "plain.yml"
    plain.write_text(BASE)
    no_stop = load_train_config("ppo", plain)
    assert callbacks.eval_freq(cfg, TrainSettings(tmp_path / "a")) == 0
    assert callbacks.eval_freq(cfg, TrainSettings(tmp_path / "a", timesteps=512)) == 20_000  # the stop is off
    assert callbacks.eval_freq(no_stop, TrainSettings(tmp_path / "a")) == 20_000
    assert callbacks.eval_freq(cfg, TrainSettings(tmp_path / "a", eval_freq=256)) == 256  # as asked, beside it


def test_an_early_stopped_run_is_deterministic(tmp_path, scripted):
    a = _train(_config(tmp_path), tmp_path / "a")
    scripted.clear()
    b = _train(_config(tmp_path), tmp_path / "b")
    assert a["timesteps_done"] == b["timesteps_done"] == 640
    assert sha256(tmp_path / "a" / "policy.pt") == sha256(tmp_path / "b" / "policy.pt")
    assert (tmp_path / "a" / "normalization.json").read_text() == (tmp_path / "b" / "normalization.json").read_text()


def test_every_evaluation_plays_the_same_seeded_episodes(tmp_path):
    from stable_baselines3 import PPO

    from pivot_gym.agents.stack import build_vec_stack

    cfg = load_train_config("ppo", _config(tmp_path))
    env = build_vec_stack(cfg, "native", 3, None, evaluation=True, normalize=cfg.normalize).env
    model = PPO("MlpPolicy", env, seed=0, n_steps=64, batch_size=64)
    seen: list[np.ndarray] = []
    reset = env.reset

    def first_episodes() -> np.ndarray:  # the episodes' draws (mu_tors, start and goal angles) at their reset
        obs = reset()
        infos = env.venv.reset_infos  # VecNormalize over the native adapter
        seen.append(np.array([[i["privileged"]["mu_tors"], i["theta_0"], i["theta_goal"]] for i in infos]))
        return obs

    env.reset = first_episodes
    for seed in (123, 123, 124):
        callbacks.success_rate(model, env, seed)
    assert np.array_equal(seen[0], seen[1]) and not np.array_equal(seen[0], seen[2])


def test_resuming_a_stopped_run_trains_nothing_and_keeps_its_record(tmp_path, scripted):
    out = tmp_path / "run"
    _train(_config(tmp_path), out)
    before = sha256(out / "policy.pt")
    info = _train(_config(tmp_path), out, resume=True, trust=True)
    assert info["timesteps_done"] == 640 and [(s["from_step"], s["to_step"]) for s in info["segments"]] == [
        (0, 640),
        (640, 640),
    ]
    assert info["stop_at_success"]["stopped_at"] == 640 and len(info["stop_at_success"]["history"]) == 5
    assert sha256(out / "policy.pt") == before and len(scripted) == 5  # no evaluation, no training


def test_an_explicit_budget_trains_it_without_the_stop(tmp_path, scripted):
    out = tmp_path / "run"
    info = _train(_config(tmp_path), out, timesteps=1024)
    assert info["timesteps_done"] == 1024 and scripted == []
    assert info["stop_at_success"]["off"] == "an explicit timesteps budget"
    # and resuming a stopped run with a budget continues to it
    _train(_config(tmp_path), tmp_path / "stopped")
    more = _train(_config(tmp_path), tmp_path / "stopped", resume=True, trust=True, timesteps=1024)
    assert more["timesteps_done"] == 1024


def test_the_stop_is_not_part_of_what_a_resume_compares(tmp_path):
    with_stop = config_record(load_train_config("ppo", _config(tmp_path)), 0)
    plain = tmp_path / "plain.yml"
    plain.write_text(BASE)
    assert with_stop == config_record(load_train_config("ppo", plain), 0)


@pytest.mark.parametrize(
    ("rule", "message"),
    [
        ("{success: 1.5}", r"StopAtSuccess.success: must lie in \(0, 1\], got 1.5"),
        ("{success: 0}", r"StopAtSuccess.success: must lie in \(0, 1\], got 0"),
        ("{episodes: 51}", r"StopAtSuccess.episodes: must be between 1 and 50, got 51"),
        ("{evaluations: 0}", r"StopAtSuccess.evaluations: must be between 1 and 100, got 0"),
        ("{every: 2.5}", r"StopAtSuccess.every: expected a whole number, got 2.5"),
        ("{patience: 3}", r"StopAtSuccess: unknown key\(s\) \['patience'\]"),
    ],
)
def test_a_bad_rule_is_refused_naming_the_value_and_its_limit(tmp_path, rule, message):
    with pytest.raises(ConfigError, match=message):
        load_train_config("ppo", _config(tmp_path, rule))


def test_the_command_exits_2_on_a_bad_rule(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--algo", "ppo", "--config", str(_config(tmp_path, "{success: 1.5}")), "--out", str(tmp_path / "r")])
    assert exc.value.code == 2
    assert "StopAtSuccess.success: must lie in (0, 1], got 1.5" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_two_stops_are_refused(tmp_path):
    path = tmp_path / "two.yml"
    path.write_text(BASE + f"  callback:\n    - {STOP}: {RULE}\n    - {STOP}: {RULE}\n")
    with pytest.raises(ConfigError, match="named 2 times: at most once"):
        load_train_config("ppo", path)


def test_outside_pivot_gym_train_it_builds_its_own_evaluation(tmp_path):
    """As rl-zoo3 runs it: built from its keyword arguments over SB3's own DummyVecEnv stack."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    env = VecNormalize(make_vec_env("PivotEnv-v0", n_envs=2, seed=0, env_kwargs={"max_episode_steps": 25}))
    model = PPO("MlpPolicy", env, seed=0, n_steps=64, batch_size=64, n_epochs=1)
    stop = callbacks.StopAtSuccess(success=1.0, evaluations=100, episodes=3, every=128)  # never stops
    model.learn(512, callback=stop)
    assert stop.eval_env.num_envs == 3 and [h[0] for h in stop.record["history"]] == [128, 256, 384, 512]
    assert stop.eval_env.obs_rms.mean.tolist() == env.obs_rms.mean.tolist()  # the training statistics of the end


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_evaluation_acts_as_predict_does(algo):
    """The stop's evaluation takes the deterministic actions model.predict gives, bit for bit."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env("PivotEnv-v0", n_envs=4, seed=0)
    model = (PPO if algo == "ppo" else SAC)("MlpPolicy", env, seed=0, **({"n_steps": 64} if algo == "ppo" else {}))
    obs = env.reset() * 3.0  # far from 0: actions at the bounds too
    expected, _ = model.predict(obs, deterministic=True)
    model.policy.set_training_mode(False)
    assert np.array_equal(callbacks.deterministic_actions(model.policy, obs), expected)
