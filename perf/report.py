"""pivot-gym's speed in one report, every figure beside the yardstick P measured in the same run.

    python perf/report.py --json results/perf_report.json          # every section (~35-45 min on 2 cores)
    python perf/report.py --only yardstick default-command          # the default training command against P
    python perf/report.py --only jax-env --jax-sizes 1024 4096      # a subset

Sections (``--only``; all by default, in this order):
  * ``yardstick``: P, the wall time of 1e5 SB3 PPO steps on Pendulum-v1 (8 DummyVecEnv, n_steps 256, batch 256,
    one thread: :func:`perf.bench_training.yardstick`), at the start and again at the end;
  * ``env``: env steps/s of the numba envs, the scalar env and the vector env at N = 64/1024/4096 with 1 and 2
    threads, alone and beside a competing CPU-bound process: ``perf/bench_env.py`` run as its own process (its
    figures are its own; this report does not measure them twice);
  * ``jax-env``: env steps/s of the JAX env (``pivot_gym.jax.PivotJaxEnv``) under ``jit(vmap)`` for N = 1024 to
    65536 envs: a ``lax.scan`` of ``--jax-steps`` steps with uniform random actions, timed after its compilation;
  * ``sb3-time-to-success``: PPO on SB3 (configs/ppo.yml), training wall time until the deterministic policy
    succeeds on >= 95 % of 50 ``randomized`` episodes (:func:`perf.bench_training.time_to_success`, evaluation
    pauses excluded);
  * ``jax-time-to-success``: ``pivot-gym train --backend jax --algo ppo --seed k`` (its default config) for each
    of ``--jax-seeds`` (0 1 2), one command after another in one compilation cache that starts empty: each
    training's wall time (the first compiles, the later ones load the compiled program), their median, and the
    ``pivot-gym benchmark --conditions randomized`` success of each exported policy;
  * ``default-command``: ``pivot-gym train --algo ppo --seed 0`` (the default config, its early stop included):
    the command's wall time, where it stopped, and the ``randomized`` benchmark success of its policy;
  * ``recipes``: one seed of each shipped multi-seed recipe as its command runs it, ``pivot-gym train --recipe
    robust --seed 0`` (``robust-ppo``) and ``pivot-gym distill --seed 0`` (``student``): each command's wall time
    and its training's (``train_info.json``), ~15 min on 2 cores.

A section whose code is absent (no JAX env, no ``--backend jax``) is skipped with a message, not failed. Times
are printed in seconds and in P; the machine is not assumed quiet: the share of CPU time stolen by the hypervisor
is printed per section, and a P at the end that differs from the start's by > 15 % is flagged. Exit status 0
always (a measurement). ``--threads`` (default 1) is the torch and numba budget of the in-process sections.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # bench_training, as a sibling script

import bench_training  # noqa: E402

SECTIONS = (
    "yardstick",
    "env",
    "jax-env",
    "sb3-time-to-success",
    "jax-time-to-success",
    "default-command",
    "recipes",
)
JAX_SIZES = (1024, 4096, 16384, 65536)
SUCCESS = bench_training.SUCCESS


class Ran(NamedTuple):
    """A finished command: exit status, wall seconds, CPU seconds (user + system, its child processes included)
    and what it printed."""

    rc: int
    wall: float
    cpu: float
    stdout: str
    stderr: str


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_pivot_gym(*args: str, timeout: float, env: dict[str, str] | None = None) -> Ran:
    """``pivot-gym ARGS`` as its own process (``env``: variables set for it over this process's)."""
    start, cpu = time.perf_counter(), _children_cpu()
    try:
        done = subprocess.run(
            [sys.executable, "-m", "pivot_gym", *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=None if env is None else {**os.environ, **env},
        )
    except subprocess.TimeoutExpired as exc:
        wall = time.perf_counter() - start
        return Ran(124, wall, _children_cpu() - cpu, str(exc.stdout or ""), f"timed out after {timeout:.0f} s")
    return Ran(done.returncode, time.perf_counter() - start, _children_cpu() - cpu, done.stdout, done.stderr)


def run_measured(*args: str, timeout: float, env: dict[str, str] | None = None) -> tuple[Ran, dict[str, Any]]:
    """``pivot-gym ARGS`` as its own process, with the figures every whole-command section records: its exit
    status, wall and CPU seconds, the share of CPU time stolen meanwhile, and where it failed its stderr's end."""
    t0 = bench_training.cpu_times()
    ran = run_pivot_gym(*args, timeout=timeout, env=env)
    figures: dict[str, Any] = {"exit": ran.rc, "wall_s": round(ran.wall, 2), "cpu_s": round(ran.cpu, 2)}
    figures["steal_share"] = bench_training.steal_share(t0)
    if ran.rc != 0:
        figures["error"] = ran.stderr.strip()[-1000:]
    return ran, figures


def has_option(command: str, option: str) -> bool:
    """Whether ``pivot-gym COMMAND --help`` lists ``option``."""
    ran = run_pivot_gym(command, "--help", timeout=120)
    return ran.rc == 0 and option in ran.stdout + ran.stderr


def benchmark_success(run_dir: Path, out: Path, episodes: int, timeout: float) -> dict[str, Any]:
    """``pivot-gym benchmark`` of the policy in ``run_dir`` on ``randomized``: its successes and rate."""
    args = ["benchmark", "--policy", f"run={run_dir}", "--agents", "run", "--conditions", "randomized"]
    rc, _, _, _, err = run_pivot_gym(
        *args, "--episodes", str(episodes), "--no-plots", "--out", str(out), timeout=timeout
    )
    if rc != 0:
        return {"error": f"pivot-gym benchmark exited {rc}: {err.strip()[-400:]}"}
    row = next(r for r in json.loads((out / "benchmark.json").read_text())["rows"] if r["agent"] == "run")
    return {"successes": row["successes"], "episodes": int(row["episodes"]), "success": row["success_mean"]}


class Report:
    """The figures of one run: each section adds its own, printed as it goes; P converts seconds."""

    def __init__(self, threads: int) -> None:
        self.threads = threads
        self.results: dict[str, Any] = {"threads": threads}
        self.p: float | None = None
        self.p_cpu: float | None = None  # P's CPU time

    def in_p(self, seconds: float | None, cpu: float | None = None) -> str:
        """``seconds`` in P, and with ``cpu`` (a command's CPU time) that in P's CPU time too."""
        if seconds is None or self.p is None:
            return ""
        text = f" = {seconds / self.p:.2f} P"
        if cpu is not None and self.p_cpu:
            text += f" (CPU time {cpu:.1f} s = {cpu / self.p_cpu:.2f} x P's)"
        return text

    def add(self, section: str, figures: dict[str, Any], line: str) -> None:
        self.results[section] = figures
        print(f"[{section}] {line}", flush=True)


def yardstick(report: Report, args: argparse.Namespace) -> None:
    t0 = bench_training.cpu_times()
    wall, cpu = bench_training.yardstick_times(report.threads)
    report.p, report.p_cpu = round(wall, 2), round(cpu, 2)
    steal = bench_training.steal_share(t0)
    figures = {"P_s": report.p, "P_cpu_s": report.p_cpu, "steal_share": steal}
    report.add("yardstick", figures, f"P = {wall:.1f} s (CPU time {cpu:.1f} s){_steal(steal)}")


def env(report: Report, args: argparse.Namespace) -> None:
    script = HERE / "bench_env.py"
    help_text = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True).stdout
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, str(script), *shlex.split(args.env_args)]
        json_out = Path(tmp) / "env.json"
        if "--json" in help_text:
            command += ["--json", str(json_out)]
        t0 = bench_training.cpu_times()
        done = subprocess.run(command, capture_output=True, text=True, timeout=args.timeout)
        figures: dict[str, Any] = {"command": " ".join(command[1:]), "exit": done.returncode}
        figures["table"] = done.stdout
        if json_out.is_file():
            figures["figures"] = json.loads(json_out.read_text())
    figures["steal_share"] = bench_training.steal_share(t0)
    report.add("env", figures, f"perf/bench_env.py (exit {done.returncode}){_steal(figures['steal_share'])}:")
    print(done.stdout + (done.stderr[-2000:] if done.returncode else ""), flush=True)


def jax_steps_per_s(n_envs: int, steps: int, seed: int = 0) -> float:
    """Env steps/s of ``jit(vmap(step))`` over ``n_envs`` JAX envs, ``steps`` steps in one ``lax.scan`` (uniform
    random actions, the env's own autoreset), timed after a first call that compiles it."""
    import jax
    import jax.numpy as jnp

    from pivot_gym.jax import PivotJaxEnv

    env = PivotJaxEnv()
    params = env.default_params
    keys = jax.random.split(jax.random.PRNGKey(seed), n_envs)
    _, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    @jax.jit
    def rollout(state: Any, key: Any) -> tuple[Any, Any]:
        def body(carry: tuple[Any, Any], _: Any) -> tuple[tuple[Any, Any], Any]:
            state, key = carry
            key, k_act, k_step = jax.random.split(key, 3)
            actions = jax.random.uniform(k_act, (n_envs, 1), minval=-1.0, maxval=1.0)
            _, state, reward, _, _ = step(jax.random.split(k_step, n_envs), state, actions, params)
            return (state, key), jnp.sum(reward)

        (state, key), rewards = jax.lax.scan(body, (state, key), None, length=steps)
        return state, rewards

    key = jax.random.PRNGKey(seed + 1)
    jax.block_until_ready(rollout(state, key))  # compile
    start = time.perf_counter()
    jax.block_until_ready(rollout(state, key))
    return n_envs * steps / (time.perf_counter() - start)


def jax_env(report: Report, args: argparse.Namespace) -> None:
    try:
        import pivot_gym.jax  # noqa: F401
    except ImportError as exc:
        report.add("jax-env", {"skipped": str(exc)}, f"skipped: no JAX env ({exc})")
        return
    import jax

    rates = {}
    for n in args.jax_sizes:
        rates[str(n)] = round(jax_steps_per_s(n, args.jax_steps))
        print(f"  N = {n:>6}: {rates[str(n)]:,} env steps/s", flush=True)
    figures = {"device": str(jax.devices()[0]), "steps_per_call": args.jax_steps, "steps_per_s": rates}
    report.add(
        "jax-env", figures, f"JAX vmap on {figures['device']}: " + ", ".join(f"N={n} {r:,}/s" for n, r in rates.items())
    )


def sb3_time_to_success(report: Report, args: argparse.Namespace) -> None:
    runs = []
    for seed in args.seeds:
        t0 = bench_training.cpu_times()
        run = bench_training.time_to_success("ppo", seed, bench_training.DEFAULT_EVAL_EVERY["ppo"], None, args.threads)
        run["steal_share"] = bench_training.steal_share(t0)
        runs.append(run)
    walls = sorted(r["train_wall_s"] if r["reached"] else float("inf") for r in runs)
    median = walls[len(walls) // 2]
    figures = {"runs": runs, "median_train_wall_s": median}
    line = f"PPO (SB3) to >= {SUCCESS:.0%}, median of seeds {args.seeds}: {median:.1f} s{report.in_p(median)}"
    report.add("sb3-time-to-success", figures, line)


def jax_time_to_success(report: Report, args: argparse.Namespace) -> None:
    """``pivot-gym train --backend jax --algo ppo --seed k`` for each of ``--jax-seeds``, one command after another,
    all in one compilation cache that starts empty: the first command compiles the training program (a user's first
    call), the later ones load it from the cache (every later call of the same config). Each seed's training wall
    time (its ``train_info.json``: from the first reset, compilation included, evaluations excluded), the whole
    command's, and the ``randomized`` benchmark success of the policy it exported."""
    if not has_option("train", "--backend"):
        report.add(
            "jax-time-to-success", {"skipped": "no --backend option"}, "skipped: pivot-gym train has no --backend"
        )
        return
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        cache = {"JAX_COMPILATION_CACHE_DIR": str(Path(tmp) / "cache")}
        for seed in args.jax_seeds:
            out = Path(tmp) / f"seed{seed}"
            train = ("train", "--backend", "jax", "--algo", "ppo", "--seed", str(seed), "--out", str(out))
            ran, figures = run_measured(*train, "--no-progress", timeout=args.timeout, env=cache)
            figures.update(seed=seed, cache="empty" if not runs else f"filled by seed {args.jax_seeds[0]}")
            if ran.rc == 0:
                info = json.loads((out / "train_info.json").read_text())
                figures.update(
                    train_wall_s=info["wall_time_s"],
                    timesteps_done=info["timesteps_done"],
                    status=info["status"],
                    training_evaluation=info.get("final_evaluation", {}).get("success"),
                    benchmark=benchmark_success(out, Path(tmp) / f"bench{seed}", args.episodes, args.timeout),
                )
            runs.append(figures)
            print(f"  seed {seed} (compilation cache {figures['cache']}): {_jax_run_line(report, figures)}", flush=True)
    walls = sorted(r.get("train_wall_s", float("inf")) for r in runs)
    median = walls[len(walls) // 2]
    result: dict[str, Any] = {"runs": runs, "median_train_wall_s": median}
    result["cold_train_wall_s"] = runs[0].get("train_wall_s")
    line = (
        f"PPO (JAX) to >= {SUCCESS:.0%}, seeds {args.jax_seeds} one after another: median training "
        f"{median:.1f} s{report.in_p(median)}; the first (an empty compilation cache) "
        f"{result['cold_train_wall_s']} s{report.in_p(result['cold_train_wall_s'])}"
    )
    report.add("jax-time-to-success", result, line)


def _jax_run_line(report: Report, figures: dict[str, Any]) -> str:
    if figures["exit"] != 0:
        return f"exit {figures['exit']}: {figures.get('error', '')[-300:]}"
    return (
        f"training {figures['train_wall_s']} s{report.in_p(figures['train_wall_s'])}, whole command "
        f"{figures['wall_s']} s{_steal(figures['steal_share'])}, {figures['timesteps_done']} steps "
        f"({figures['status']}), evaluation {figures['training_evaluation']}; "
        f"randomized {_rate(figures['benchmark'])}"
    )


def default_command(report: Report, args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep / "default-command" if args.keep is not None else Path(tmp) / "run"
        if out.exists():
            why = f"{out} exists: --keep takes a new folder"
            report.add("default-command", {"error": why}, why)
            return
        (rc, wall, cpu, _, _), figures = run_measured(
            "train", "--algo", "ppo", "--seed", "0", "--out", str(out), timeout=args.timeout
        )
        if rc == 0:
            info = json.loads((out / "train_info.json").read_text())
            stop = info.get("stop_at_success") or {}
            figures.update(
                timesteps_done=info["timesteps_done"],
                train_wall_s=info["wall_time_s"],
                stopped_at=stop.get("stopped_at"),
                stop_history=stop.get("history"),
                benchmark=benchmark_success(out, Path(tmp) / "bench", args.episodes, args.timeout),
            )
    line = (
        f"pivot-gym train --algo ppo --seed 0: exit {rc}, {wall:.1f} s{report.in_p(wall, cpu)}"
        f"{_steal(figures['steal_share'])}"
        f", {figures.get('timesteps_done')} steps (stopped at {figures.get('stopped_at')}); "
        f"randomized {_rate(figures.get('benchmark', {}))}"
    )
    report.add("default-command", figures, line)


# The shipped recipes trained with several seeds: the agent they ship as and one seed's command.
RECIPES = {
    "robust-ppo": ("train", "--recipe", "robust", "--algo", "ppo", "--seed", "0", "--no-progress"),
    "student": ("distill", "--seed", "0", "--no-progress"),
}


def recipes(report: Report, args: argparse.Namespace) -> None:
    for agent, command in RECIPES.items():
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            (rc, wall, cpu, _, _), measured = run_measured(*command, "--out", str(out), timeout=args.timeout)
            figures: dict[str, Any] = {"command": shlex.join(["pivot-gym", *command]), **measured}
            if rc == 0:
                figures["train_wall_s"] = json.loads((out / "train_info.json").read_text())["wall_time_s"]
        line = (
            f"{agent} ({figures['command']}): exit {rc}, {wall:.1f} s{report.in_p(wall, cpu)}"
            f"{_steal(figures['steal_share'])}; training {figures.get('train_wall_s')} s"
            f"{report.in_p(figures.get('train_wall_s'))}"
        )
        report.add(f"recipes/{agent}", figures, line)


RUNNERS: dict[str, Callable[[Report, argparse.Namespace], None]] = {
    "yardstick": yardstick,
    "env": env,
    "jax-env": jax_env,
    "sb3-time-to-success": sb3_time_to_success,
    "jax-time-to-success": jax_time_to_success,
    "default-command": default_command,
    "recipes": recipes,
}


def _rate(bench: dict[str, Any]) -> str:
    if "successes" not in bench:
        return bench.get("error", "not measured")
    verdict = "passes" if bench["success"] >= SUCCESS else "misses"
    return f"{bench['successes']}/{bench['episodes']} = {bench['success']:.1%} ({verdict} >= {SUCCESS:.0%})"


def _steal(share: float | None) -> str:
    return "" if share is None else f" [steal {share:.0%}]"


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS), help="sections to run")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0], help="training seeds (time to success)")
    parser.add_argument(
        "--jax-seeds", nargs="+", type=int, default=[0, 1, 2], help="training seeds of the JAX time to success"
    )
    parser.add_argument(
        "--env-args", default="", metavar="ARGS", help="options for perf/bench_env.py, e.g. '--sizes 64,1024'"
    )
    parser.add_argument("--jax-sizes", nargs="+", type=int, default=list(JAX_SIZES), help="JAX vmap sizes N")
    parser.add_argument("--jax-steps", type=int, default=200, help="JAX steps per timed call")
    parser.add_argument("--episodes", type=int, default=52, help="benchmark episodes (the benchmark's default)")
    parser.add_argument("--threads", type=int, default=1, help="torch and numba threads of in-process sections")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds allowed to each command")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    parser.add_argument(
        "--keep", type=Path, default=None, metavar="DIR", help="keep the default command's run folder in DIR"
    )
    return parser


def run_sections(args: argparse.Namespace, report: Report) -> dict[str, Any]:
    """Every section asked for in ``args.only`` in table order, then P again (where measured)."""
    for section in SECTIONS:
        if section in args.only:
            RUNNERS[section](report, args)
    if report.p is not None and len(args.only) > 1:
        wall, cpu = bench_training.yardstick_times(report.threads)
        report.results.update(P_end_s=round(wall, 2), P_end_cpu_s=round(cpu, 2))
        drift = abs(wall - report.p) / report.p
        flag = f": {drift:.0%} off the first, the ratios are not reliable" if drift > 0.15 else ""
        print(f"[yardstick] P again at the end: {wall:.1f} s (CPU time {cpu:.1f} s){flag}", flush=True)
    return report.results


def main(argv: list[str] | None = None) -> int:
    from pivot_gym.openmp import sleep_idle_openmp_threads

    sleep_idle_openmp_threads()  # before torch or numba's parallel layer loads
    args = parser().parse_args(argv)
    import pivot_gym  # noqa: F401  (registers the envs)

    results = run_sections(args, Report(args.threads))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
