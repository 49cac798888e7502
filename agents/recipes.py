"""Named training recipes for ``pivot-gym train --recipe``: an env id and a config per algorithm.

A recipe is a one-word name for a pair the user could also give as ``--env ID --config FILE``; it exists so that
the training that matches a goal is one command, and so that the name says what the policy is good for:

* ``ideal``: PivotEnv-v0 with ``configs/<algo>.yml`` (the command's default). Exact readings and an ideal
  gripper: the most precise policies on the ideal plant, which fail the realistic sensors.
* ``robust``: PivotEnvRealistic-v0 with ``configs/<algo>_robust.yml``: a residual policy on the ``adaptive-tuned``
  controller, trained over every sim-to-real factor from its ideal end to the realistic preset's far end. Its
  shipped seeds pass every condition of the default benchmark, ``realistic`` included (docs/training.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pivot_gym.configs import CONFIG_DIR

__all__ = ["DEFAULT_RECIPE", "RECIPES", "Recipe", "recipe_config"]


@dataclass(frozen=True)
class Recipe:
    """An env id, the config file of each algorithm (in the packaged configs), and what the policy is for."""

    name: str
    env_id: str
    configs: dict[str, str]
    summary: str
    run_prefix: str  # the default run folder is runs/<algo><run_prefix>_seed<seed>


RECIPES: dict[str, Recipe] = {
    "ideal": Recipe(
        "ideal",
        "PivotEnv-v0",
        {"ppo": "ppo.yml", "sac": "sac.yml"},
        "the ideal plant with exact readings: precise there, fails realistic sensors",
        "",
    ),
    "robust": Recipe(
        "robust",
        "PivotEnvRealistic-v0",
        {"ppo": "ppo_robust.yml", "sac": "sac_robust.yml"},
        "a residual on adaptive-tuned over the sim-to-real factors: passes the realistic conditions",
        "_robust",
    ),
}
DEFAULT_RECIPE = "ideal"


def recipe_config(name: str, algo: str) -> tuple[str, Path]:
    """(env id, config file) of recipe ``name`` for ``algo``; ValueError naming the choices where there is none."""
    if name not in RECIPES:
        raise ValueError(f"unknown recipe {name!r}; choose one of {sorted(RECIPES)}")
    recipe = RECIPES[name]
    if algo not in recipe.configs:
        raise ValueError(f"recipe {name!r} has no config for --algo {algo}; it has {sorted(recipe.configs)}")
    return recipe.env_id, CONFIG_DIR / recipe.configs[algo]
