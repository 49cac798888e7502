"""``pivot-gym train --recipe``: each name is an env id and a packaged config that load, the command trains that
pair into its own default run folder, and a recipe given with --env or --config (or the JAX backend's other
recipes) is refused with exit 2 before anything is built."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("stable_baselines3")

from pivot_gym.agents import train as train_module
from pivot_gym.agents.config import load_train_config
from pivot_gym.agents.recipes import RECIPES, recipe_config


@pytest.mark.parametrize("name", sorted(RECIPES))
def test_every_recipe_names_a_config_that_loads_for_its_env(name: str) -> None:
    for algo in RECIPES[name].configs:
        env_id, path = recipe_config(name, algo)
        cfg = load_train_config(algo, path, env_id)
        assert cfg.env_id == env_id == RECIPES[name].env_id and Path(cfg.source) == path


def test_the_robust_recipe_is_the_realistic_residual() -> None:
    env_id, path = recipe_config("robust", "ppo")
    cfg = load_train_config("ppo", path, env_id)
    assert env_id == "PivotEnvRealistic-v0" and path.name == "ppo_robust.yml" and cfg.residual is not None


def test_an_unknown_recipe_or_algorithm_is_named() -> None:
    with pytest.raises(ValueError, match=r"unknown recipe 'fast'; choose one of \['ideal', 'robust'\]"):
        recipe_config("fast", "ppo")
    with pytest.raises(ValueError, match="no config for --algo td3"):
        recipe_config("robust", "td3")


def test_the_command_trains_the_recipes_pair_into_its_own_folder(monkeypatch, tmp_path) -> None:
    seen: dict[str, Any] = {}

    def fake_train(cfg: Any, settings: Any) -> dict[str, Any]:
        seen.update(cfg=cfg, settings=settings)
        return {"algo": "ppo", "seed": settings.seed, "status": "completed", "timesteps_done": 0, "wall_time_s": 0.0}

    monkeypatch.setattr(train_module, "train", fake_train)
    monkeypatch.chdir(tmp_path)
    assert train_module.main(["--algo", "ppo", "--recipe", "robust", "--seed", "3", "--no-progress"]) == 0
    assert seen["cfg"].env_id == "PivotEnvRealistic-v0" and Path(seen["cfg"].source).name == "ppo_robust.yml"
    assert seen["settings"].out == Path("runs") / "ppo_robust_seed3"
    assert train_module.main(["--algo", "sac", "--recipe", "ideal", "--no-progress"]) == 0
    assert seen["cfg"].env_id == "PivotEnv-v0" and seen["settings"].out == Path("runs") / "sac_seed0"
    assert not (tmp_path / "runs").exists()  # nothing written by the command itself


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--recipe", "robust", "--env", "PivotEnv-v0"], "names the env and the config: not with --env"),
        (["--recipe", "robust", "--config", "x.yml"], "not with --config"),
        (["--recipe", "robust", "--backend", "jax"], "--backend jax trains the ideal recipe only"),
    ],
)
def test_a_recipe_with_what_it_sets_exits_2(argv: list[str], message: str, capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        train_module.main(["--algo", "ppo", *argv])
    assert exc.value.code == 2 and message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
