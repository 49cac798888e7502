"""The agents of ``pivot-gym benchmark``: the shipped learned policies, the scripted baselines and
the design-rate rows, each a row of the tables (:class:`AgentSpec`) with one factory per training seed.

A learned agent is one or several training seeds (:func:`seed_folders`): a run folder (or a
checkpoint), or a folder of seed run folders; each seed is loaded once, behind :class:`FastPolicy`,
after checking that it was trained on the benchmark's task (:mod:`pivot_gym.bench.trained_env`).
The shipped ones live in ``agents/pretrained/`` (:func:`shipped_policies`). A scripted baseline is
built per batch from the episodes' reset info (:func:`baseline_factory`); the design-rate rows are
the adaptive and model-free controllers at the thesis's 1e-4 s step, over the same 6 s
(:func:`design_rate_env`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from pivot_gym.agents.algos import ALGOS
from pivot_gym.baselines.agents import AGENT_NAMES, PUBLISHED_AGENT_NAMES, REFERENCE_AGENT_NAMES
from pivot_gym.envs.registration import DEFAULT_MAX_EPISODE_STEPS
from pivot_gym.runner import AgentFactory, plant_rate
from pivot_gym.spaces import DEFAULT_CONTROL_PERIOD

__all__ = [
    "BASELINE_NAMES",
    "DEFAULT_AGENTS",
    "DESIGN_RATE",
    "DESIGN_RATE_AGENTS",
    "EPISODE_TIME",
    "HARD_AGENTS",
    "PRETRAINED_DIR",
    "RATE_LABEL",
    "ROBUST_AGENTS",
    "AgentSpec",
    "FastPolicy",
    "agent_factories",
    "agent_specs",
    "baseline_factory",
    "design_rate_env",
    "holds_policy",
    "seed_folders",
    "shipped_policies",
]

# Package data of pivot_gym.agents; pip installs it as plain files.
PRETRAINED_DIR = Path(str(resources.files("pivot_gym.agents"))) / "pretrained"
# The ideal-sim learned agents (one shipped policy per algorithm) first, then the scripted baselines.
DEFAULT_AGENTS = (*ALGOS, *AGENT_NAMES)
# Every scripted baseline a run may name: the default rows, the published controllers (opt-in) and the
# privileged reference (run in its own env: exact readings, an ideal gripper; pivot_gym.bench.episodes).
BASELINE_NAMES = (*AGENT_NAMES, *PUBLISHED_AGENT_NAMES, *REFERENCE_AGENT_NAMES)
# Learned agents trained on PivotEnvRealistic-v0 (several training seeds each), when shipped.
ROBUST_AGENTS = tuple(f"robust-{a}" for a in ALGOS)
# Learned agents for the hard tier (several training seeds each), when shipped: ``student``, distilled on
# PivotEnvHard-v0 from the privileged teacher (pivot-gym distill). They run by default where a hard-tier
# condition runs, and elsewhere when named.
HARD_AGENTS = ("student",)

# The thesis's controllers at its solver step (every plant step of 1e-4 s), over the same 6 s.
DESIGN_RATE = 1e-4
RATE_LABEL = "1e-4"  # DESIGN_RATE as the row names and the tables write it
EPISODE_TIME = DEFAULT_MAX_EPISODE_STEPS * DEFAULT_CONTROL_PERIOD  # s (600 steps of 10 ms)
DESIGN_RATE_AGENTS = {f"{name}@{RATE_LABEL}s": name for name in ("adaptive", "model-free")}


def design_rate_env(episode_time: float | None = None) -> dict[str, Any]:
    """Env settings of the design-rate rows: every 1e-4 s plant step, episodes of the same ``episode_time``
    (s; None: the env's 6 s)."""
    seconds = EPISODE_TIME if episode_time is None else episode_time
    return {**plant_rate(DESIGN_RATE), "max_episode_steps": round(seconds / DESIGN_RATE)}


def holds_policy(folder: Path) -> bool:
    """Whether ``folder`` holds a policy in any form the loader reads (safe, pickled, rl-zoo3 log folder)."""
    from pivot_gym.agents.artifacts import policy_form

    return policy_form(folder) is not None


def seed_folders(path: Path) -> list[Path]:
    """The training seeds of a learned agent: ``path`` itself if it holds a policy (a run folder or a
    checkpoint), else its subfolders that do (sorted by name), else ``[path]`` (loading then says why)."""
    path = Path(path)
    if holds_policy(path) or not path.is_dir():
        return [path]
    seeds = sorted((p for p in path.iterdir() if p.is_dir() and holds_policy(p)), key=lambda p: p.name)
    return seeds or [path]


def baseline_factory(name: str) -> AgentFactory:
    """The scripted baseline ``name`` built from each batch's reset info (its known parameters; the
    privileged oracle also its true mu_tors)."""
    from pivot_gym.baselines.agents import make_agent

    def factory(info: Mapping[str, Any]) -> Any:
        if name == "adaptive-oracle":
            # Privileged: the oracle is handed each episode's true mu_tors.
            return make_agent(name, info, mu_tors=np.asarray(info["privileged"]["mu_tors"], dtype=float))
        return make_agent(name, info)

    return factory


class FastPolicy:
    """A trained agent's deterministic ``predict`` without SB3's per-call bookkeeping (switching
    the modules to eval mode, building a distribution object): the same network calls in the same
    order on the same tensors, so the same actions bit for bit (tests/test_robust_benchmark.py),
    at a fraction of the cost for the benchmark's thousands of small batches. Anything other than
    an MLP PPO/A2C (Gaussian) or SAC policy without gSDE falls back to the agent's own predict."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.policy: Any = None
        self._act: Any = None
        try:
            from stable_baselines3.common.distributions import DiagGaussianDistribution
            from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
            from stable_baselines3.sac.policies import SACPolicy
        except ImportError:
            return
        policy: Any = agent.model if isinstance(agent.model, BasePolicy) else getattr(agent.model, "policy", None)
        self.policy = policy
        if isinstance(policy, ActorCriticPolicy) and isinstance(policy.action_dist, DiagGaussianDistribution):
            if not policy.use_sde:

                def act(obs: Any) -> Any:
                    # What get_distribution does (BaseModel's extract_features, the actor's extractor).
                    features: Any = BasePolicy.extract_features(policy, obs, policy.pi_features_extractor)
                    return policy.action_net(policy.mlp_extractor.forward_actor(features))

                self._act = act
        elif isinstance(policy, SACPolicy) and not policy.actor.use_sde:
            import torch

            actor = policy.actor

            def act_sac(obs: Any) -> Any:
                features = actor.extract_features(obs, actor.features_extractor)
                return torch.tanh(actor.mu(actor.latent_pi(features)))

            self._act = act_sac

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        if self._act is None or not deterministic or self.policy.training:
            return self.agent.predict(observation, state, episode_start, deterministic)
        import torch

        policy = self.policy
        inputs, state, base = self.agent.policy_input(np.asarray(observation), state, episode_start)
        obs, _ = policy.obs_to_tensor(inputs)
        with torch.no_grad():
            actions = self._act(obs)
        actions = actions.cpu().numpy().reshape((-1, *policy.action_space.shape))
        if policy.squash_output:
            actions = policy.unscale_action(actions)
        else:
            actions = np.clip(actions, policy.action_space.low, policy.action_space.high)
        applied = self.agent.finish(actions, base, observation)
        return applied, self.agent.remember(applied, state)


def _trained_factory(name: str, run_dir: Path, trust: bool) -> AgentFactory:
    """The policy in ``run_dir``, loaded now, after checking that it was trained on the benchmark's task
    (:func:`pivot_gym.bench.trained_env.check_trained_env`: TaskMismatchError naming the setting)."""
    from pivot_gym.agents.artifacts import load_trained
    from pivot_gym.bench.trained_env import check_trained_env

    trained = load_trained(run_dir, trust=trust)
    check_trained_env(name, run_dir, trained)
    agent = FastPolicy(trained)
    return lambda info: agent


@dataclass(frozen=True)
class AgentSpec:
    """One row of the tables: its name, the factory of each of its seeds (block name -> factory),
    its kind ("learned", "baseline" or "design-rate") and the env settings it runs with."""

    name: str
    blocks: dict[str, AgentFactory]
    kind: str
    policy_dirs: tuple[Path, ...] = ()

    @property
    def n_seeds(self) -> int:
        return len(self.blocks)


def agent_specs(names: Sequence[str], policies: Mapping[str, Path], trust: bool) -> list[AgentSpec]:
    """The rows ``names`` in order: a scripted baseline, a design-rate row, or a learned agent loaded now from
    ``policies[name]`` (each training seed; pickled files only with ``trust``; each checked to be trained on
    the benchmark's task, :mod:`pivot_gym.bench.trained_env`). ValueError for an unknown name or a policy
    named like a built-in agent."""
    clash = sorted(set(policies) & (set(BASELINE_NAMES) | set(DESIGN_RATE_AGENTS)))
    if clash:
        raise ValueError(f"policy name(s) {clash} are built-in agents; give your policy another name")
    out = []
    for name in names:
        if name in BASELINE_NAMES:
            out.append(AgentSpec(name, {name: baseline_factory(name)}, "baseline"))
        elif name in DESIGN_RATE_AGENTS:
            out.append(AgentSpec(name, {name: baseline_factory(DESIGN_RATE_AGENTS[name])}, "design-rate"))
        elif name in policies:
            dirs = seed_folders(Path(policies[name]))
            blocks = {f"{name}/{d.name}" if len(dirs) > 1 else name: _trained_factory(name, d, trust) for d in dirs}
            out.append(AgentSpec(name, blocks, "learned", tuple(dirs)))
        else:
            known = (*BASELINE_NAMES, *DESIGN_RATE_AGENTS)
            raise ValueError(f"unknown agent {name!r}: not a baseline {known} and no policy given for it")
    return out


def shipped_policies() -> dict[str, Path]:
    """The learned agents shipped in agents/pretrained/ (those present): ``ppo``, ``sac`` (one seed)
    and ``robust-ppo``, ``robust-sac``, ``student`` (seed folders)."""
    out = {}
    for name in (*ALGOS, *ROBUST_AGENTS, *HARD_AGENTS):
        folder = PRETRAINED_DIR / name
        if folder.is_dir() and holds_policy(seed_folders(folder)[0]):  # a run folder, or seed folders
            out[name] = folder
    return out


def agent_factories(names: Sequence[str], policies: Mapping[str, Path], trust: bool = False) -> dict[str, AgentFactory]:
    """name -> factory(reset_info) -> agent, one per training seed (``NAME/<seed folder>`` for an agent
    given as a folder of seeds). Learned agents come from ``policies[name]``, loaded when this is
    called, so a bad policy fails early."""
    return {block: f for spec in agent_specs(names, policies, trust) for block, f in spec.blocks.items()}
