"""Every shipped policy was trained with the config that ships beside it: editing a config without
retraining its policy (or shipping a policy trained from another one) fails here, naming the setting.
What a config does not state (the env's and the reward's code defaults) is not checked here."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")

from pivot_gym.agents.config import load_train_config
from pivot_gym.agents.run_folder import config_record
from pivot_gym.bench.roster import PRETRAINED_DIR
from pivot_gym.configs import CONFIG_DIR

IDEAL, REALISTIC = "PivotEnv-v0", "PivotEnvRealistic-v0"

SHIPPED = {
    "ppo": ("ppo", "ppo.yml", IDEAL),
    "sac": ("sac", "sac.yml", IDEAL),
    **{f"robust-ppo/seed{k}": ("ppo", "ppo_robust.yml", REALISTIC) for k in range(5)},
    **{f"robust-sac/seed{k}": ("sac", "sac_robust.yml", REALISTIC) for k in range(5)},
}


# Distilled by `pivot-gym distill` from configs/distill.yml (pivot_gym.agents.distill_cli).
DISTILLED = {f"student/seed{k}": "PivotEnvHard-v0" for k in range(5)}


def test_every_shipped_policy_folder_is_checked():
    folders = {str(p.parent.relative_to(PRETRAINED_DIR)) for p in PRETRAINED_DIR.rglob("train_info.json")}
    assert folders == set(SHIPPED) | set(DISTILLED)


@pytest.mark.parametrize("folder", sorted(DISTILLED))
def test_shipped_student_was_distilled_with_the_shipped_config(folder: str):
    from pivot_gym.agents.distill import settings_json
    from pivot_gym.agents.distill_cli import load_distill_config

    env_id = DISTILLED[folder]
    info = json.loads((PRETRAINED_DIR / folder / "train_info.json").read_text())
    manifest = json.loads((PRETRAINED_DIR / folder / "manifest.json").read_text())
    now = settings_json(load_distill_config(CONFIG_DIR / "distill.yml", env_id))
    differ = {k: (info["settings"].get(k), v) for k, v in now.items() if info["settings"].get(k) != v}
    assert not differ, f"{folder} was distilled with other settings than configs/distill.yml (then, now): {differ}"
    assert (info["method"], info["status"], info["seed"]) == ("dagger", "completed", int(folder[-1]))
    assert (manifest["env_id"], manifest["frame_stack"], manifest["action_history"]) == (
        env_id,
        now["frame_stack"],
        True,
    )
    assert manifest["num_timesteps"] == info["timesteps_done"] and manifest["env_kwargs"] == now["env_kwargs"]


@pytest.mark.parametrize("folder", sorted(SHIPPED))
def test_shipped_policy_was_trained_with_the_shipped_config(folder: str):
    algo, config, env_id = SHIPPED[folder]
    info = json.loads((PRETRAINED_DIR / folder / "train_info.json").read_text())
    # PPO ends on a whole rollout, so it may run a little past the steps asked for
    assert info["status"] == "completed" and info["timesteps_done"] >= info["timesteps_requested"]
    cfg = load_train_config(algo, CONFIG_DIR / config, env_id)
    assert info["timesteps_requested"] == cfg.n_timesteps, f"{folder}: {info['timesteps_requested']} steps"
    now = config_record(cfg, info["seed"])
    then = info["run_config"]
    differ = {k: (then.get(k), now.get(k)) for k in set(then) | set(now) if then.get(k) != now.get(k)}
    assert not differ, f"{folder} was trained with other settings than configs/{config} (trained, now): {differ}"
    assert then["seed"] == (int(folder[-1]) if "/seed" in folder else 0)
    # config_record leaves out the vec-env wrappers (PPO's StaggeredStart); they are recorded beside it
    wrappers = [[name, kwargs] for name, kwargs in cfg.vec_env_wrapper]
    assert info.get("vec_env_wrapper", []) == wrappers, folder


@pytest.mark.parametrize("folder", sorted(SHIPPED))
def test_train_record_belongs_to_the_policy_beside_it(folder: str):
    """The manifest (which holds policy.pt's SHA-256) and train_info.json come from the same run."""
    algo, _, env_id = SHIPPED[folder]
    info = json.loads((PRETRAINED_DIR / folder / "train_info.json").read_text())
    manifest = json.loads((PRETRAINED_DIR / folder / "manifest.json").read_text())
    assert (manifest["algo"], manifest["env_id"]) == (algo, env_id) == (info["algo"], info["env_id"])
    assert manifest["num_timesteps"] == info["timesteps_done"], folder
    assert manifest["env_kwargs"] == info["run_config"]["env_kwargs"], folder


def test_the_distillation_mix_restates_the_hard_preset():
    """configs/distill.yml's env_mix spells out PivotEnvHard-v0's ranges; they are the preset's."""
    import numpy as np

    from pivot_gym.agents.distill_cli import load_distill_config
    from pivot_gym.bench.hard import HARD_CONDITIONS
    from pivot_gym.sim2real.presets import HARD_KWARGS, HARD_MU_TORS

    mix = load_distill_config(CONFIG_DIR / "distill.yml").env_mix
    assert [dict(part) for part in mix[:2]] == [{}, {"actuator": {}}]
    preset = {k: v for k, v in HARD_KWARGS["randomize"].items() if k not in ("theta_0", "theta_goal")}
    assert set(mix[2]["randomize"]) == set(preset) and mix[2]["move_time"] == 2.0
    for key, (low, high) in preset.items():
        np.testing.assert_allclose(mix[2]["randomize"][key], [low, high], rtol=1e-12, err_msg=key)
    camera = {k: v for k, v in mix[3].items() if k != "sensors"}
    assert camera == {"move_time": 2.0, "actuator": {}, "randomize": {"mu_tors": list(HARD_MU_TORS)}}
    # the camera at its severe end, as the hard-camera condition reads it (YAML lists for its tuples)
    severe = HARD_CONDITIONS["hard-camera"].env_kwargs["sensors"]
    assert json.loads(json.dumps(mix[3]["sensors"])) == json.loads(json.dumps(severe))
