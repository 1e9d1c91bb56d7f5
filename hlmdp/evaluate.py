"""Evaluation harness: run a policy for N episodes over seeds in a gymnasium environment.

A *policy* is a :class:`hlmdp.policies.Policy` (``reset(seed=None)``, ``act(obs) -> action``; its
``new_episode()`` is called after every ``env.reset``, e.g. to restart the MuJoCo LMDP policy's
macro-step schedule), a stable-baselines3-style model (``predict(obs, deterministic=...)``), a function
``obs -> action``, or a factory ``policy(env, seed) -> policy`` called once per seed
(:func:`hlmdp.policies.as_policy` tells them apart by type and signature). For every seed
the environment and the policy are seeded with that seed (episode ``e`` of seed ``s`` resets the env with
seed ``s * 100_003 + e``), so the same seeds give the same numbers. Success is ``info["success"]`` when the
env reports it (hlmdp envs, the dm_control adapter), else ``terminated``.

Reported per metric (``success``, ``return``, ``steps``): the mean over all episodes, the per-seed means,
and their standard deviation across seeds (the spread over seeds).

``hlmdp evaluate ENV_ID --policy qlearning`` on a MuJoCo id trains and evaluates tabular Q-learning on
:class:`hlmdp.envs.cell_action_env.CellActionEnv` around the env: observations are the cells of the scene's
LMDP graph (of the true ``qpos``), actions the ``3**nu`` controls ``{lo, 0, hi}**nu`` held for a macro-step;
rewards, termination and success are the env's own. This needs the macro-step id
(``hlmdp/<Name>Macro-v0``) and, for reachers, a fixed target (``--options '{"goal": "target"}'``);
physics-step ids, reachers with random targets and dm_control's suite ids are refused with an error saying
so (:meth:`CellActionEnv.for_env <hlmdp.envs.cell_action_env.CellActionEnv.for_env>`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from hlmdp import policies
from hlmdp.envs.cell_action_env import CellActionEnv
from hlmdp.envs.descriptions import MuJoCoTask
from hlmdp.envs.dm_control_env import DMControlEnv, DMEnvironment, dm_environment
from hlmdp.envs.registry import DMC_ENV_IDS, MUJOCO_ENV_IDS
from hlmdp.parallel import Backend, add_backend_arguments, check_stop
from hlmdp.policies import BatchPolicy, Policy, PolicyFactory, PredictModel, as_policy
from hlmdp.policies.adapters import required_positional
from hlmdp.utils import available_memory, output_file, progress, write_json

__all__ = ["add_arguments", "evaluate", "evaluate_vec", "main"]

METRICS = ("success", "return", "steps")
PolicyFactoryFn = Callable[[gym.Env, int], Policy]


def _make_env(env: str | gym.Env | DMEnvironment, env_kwargs: dict | None) -> tuple[gym.Env, bool]:
    if isinstance(env, str):  # the hlmdp/... ids are registered by importing hlmdp
        return gym.make(env, **(env_kwargs or {})), True
    if isinstance(env, gym.Env):
        return env, False
    if dm_environment(env) is not None:  # a dm_control Environment: stepped through the adapter
        return DMControlEnv(environment=env, **(env_kwargs or {})), True
    raise TypeError(
        f"env must be an environment id, a gymnasium.Env or a dm_control Environment, got {type(env).__name__}"
    )


def _check_run(episodes: int, seeds: int | list[int], max_steps: int | None) -> list[int]:
    """The seed list of :func:`evaluate`'s ``seeds``; ``ValueError`` for a bad count, seed or step cap."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    if isinstance(seeds, int | np.integer) and not isinstance(seeds, bool):
        seed_list = list(range(int(seeds)))
    else:
        seed_list = [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("at least one seed is needed")
    if min(seed_list) < 0:
        raise ValueError(f"seeds must be >= 0, got {min(seed_list)}")
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1
    ):
        raise ValueError(f"max_steps must be a positive int or None, got {max_steps!r}")
    return seed_list


def _episode(env: gym.Env, pol: Policy, seed: int, options: dict | None, max_steps: int | None):
    """One episode from ``env.reset(seed=seed)``: ``(success, return, steps)``."""
    obs, info = env.reset(seed=seed, options=options)
    pol.new_episode()  # e.g. restart a macro-step schedule
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(pol.act(obs))
        total += float(reward)
        steps += 1
        if terminated or truncated or (max_steps is not None and steps >= max_steps):
            return bool(info.get("success", terminated)), total, steps


def _is_factory(policy: object) -> bool:
    """Whether ``policy`` is a factory ``(env, seed) -> policy``: a :class:`~hlmdp.policies.PolicyFactory`,
    or a plain function of exactly two required positional arguments (one is ``obs -> action``)."""
    if isinstance(policy, PolicyFactory):
        return True
    if isinstance(policy, Policy | PredictModel | type) or not callable(policy):
        return False
    return required_positional(policy) == 2


def evaluate(
    env: str | gym.Env | DMEnvironment,
    policy: Policy | PredictModel | Callable[..., object],
    *,
    episodes: int = 10,
    seeds: int | list[int] = 3,
    options: dict | None = None,
    env_kwargs: dict | None = None,
    max_steps: int | None = None,
) -> dict:
    """Run ``policy`` in ``env`` and summarise success, return and steps with their spread over seeds.

    Args:
        env: a registered id (``"hlmdp/FourRooms-v0"``), a ``gymnasium.Env``, or a dm_control
            ``Environment`` (run through :class:`~hlmdp.envs.dm_control_env.DMControlEnv`).
        policy: what acts, told apart by type and signature (:func:`hlmdp.policies.as_policy`): a
            :class:`hlmdp.policies.Policy`; a stable-baselines3-style model (``predict(obs,
            deterministic=...)``, asked for its deterministic action); a function ``obs -> action`` (one
            required positional argument); or a factory ``(env, seed) -> policy``, called once per seed
            (e.g. to train a Q-learner or a stable-baselines3 model with that seed): a
            :class:`~hlmdp.policies.PolicyFactory`, or a function of exactly two required positional
            arguments. Actions of models and functions are converted to the env's action space.
        episodes: episodes per seed.
        seeds: number of seeds (``0..n-1``) or an explicit list.
        options: passed to every ``env.reset`` (the task, e.g. goal cells).
        env_kwargs: passed to ``gymnasium.make``.
        max_steps: an extra cap on steps per episode (the env's own truncation applies too).

    Returns:
        ``{"success": {...}, "return": {...}, "steps": {...}, "episodes", "seeds"}`` where each metric holds
        ``mean`` (over all episodes), ``sd_over_seeds``, ``per_seed`` and ``per_episode`` (seeds x episodes).

    Raises:
        TypeError: ``policy`` is none of these (the message names the wrappers to use).
    """
    seed_list = _check_run(episodes, seeds, max_steps)
    factory = _is_factory(policy)
    if not factory:
        as_policy(policy)  # the TypeError naming what a policy is, before any env is made
    env, owned = _make_env(env, env_kwargs)
    table = {m: np.zeros((len(seed_list), episodes)) for m in METRICS}
    bar = progress(total=len(seed_list) * episodes, desc="evaluate")
    try:
        for i, seed in enumerate(seed_list):
            if factory:
                env.reset(seed=seed, options=options)  # the factory sees the task it will be scored on
                pol = as_policy(policy(env, seed), "the policy factory's result", env.action_space)
            else:
                pol = as_policy(policy, action_space=env.action_space)
            pol.reset(seed=seed)
            env.action_space.seed(seed)
            for e in range(episodes):
                check_stop()  # a Ctrl-C whose exception a finaliser swallowed still ends the run
                row = _episode(env, pol, seed * 100_003 + e, options, max_steps)
                table["success"][i, e], table["return"][i, e], table["steps"][i, e] = row
                bar.update(1)
    finally:
        bar.close()
        if owned:
            env.close()
    return _summary(table, seed_list, episodes)


def _summary(table: dict[str, np.ndarray], seed_list: list[int], episodes: int) -> dict:
    """:func:`evaluate`'s result from the seeds x episodes table of each metric."""
    out: dict = {"episodes": episodes, "seeds": seed_list}
    for m, v in table.items():
        per_seed = v.mean(axis=1)
        out[m] = {
            "mean": float(v.mean()),
            "sd_over_seeds": float(per_seed.std(ddof=1)) if len(seed_list) > 1 else 0.0,
            "per_seed": per_seed,
            "per_episode": v,
        }
    return out


def evaluate_vec(
    env_id: str,
    policy: BatchPolicy,
    *,
    episodes: int = 100,
    num_envs: int = 8,
    seed: int = 0,
    options: dict | None = None,
    env_kwargs: dict | None = None,
    vectorization_mode: str = "sync",
) -> dict:
    """Evaluate a batch-acting policy in ``gymnasium.make_vec(env_id, num_envs)``.

    Where it pays: a :class:`hlmdp.policies.BatchPolicy`, whose ``act_batch(obs) -> actions`` is vectorised
    (the grid :class:`~hlmdp.policies.LMDPPolicy`, :class:`~hlmdp.policies.QLearningPolicy`,
    ``RandomPolicy``), chooses for all sub-envs in one numpy call; ``vectorization_mode="async"`` also steps
    expensive envs in worker processes. Sub-envs are seeded ``seed, seed + 1, ...`` at the first reset and
    autoreset after each episode (gymnasium's next-step autoreset), so the numbers are deterministic for a
    seed but differ from :func:`evaluate`'s per-episode seeding. The task (``options``) is set at the first
    reset and kept.

    Returns ``success``, ``return``, ``steps`` each with ``mean``, ``sd`` and ``per_episode`` (the first
    ``episodes`` to finish, in order of finishing), and ``episodes``, ``num_envs``, ``seed``.
    """
    if not isinstance(policy, BatchPolicy):
        raise TypeError(
            f"{type(policy).__name__} has no act_batch(obs) (not a hlmdp.policies.BatchPolicy); "
            "use evaluate() for per-step policies"
        )
    for name, v in (("episodes", episodes), ("num_envs", num_envs)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be a positive int, got {v!r}")
    envs = gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode=vectorization_mode, **(env_kwargs or {})
    )
    try:
        policy.reset(seed=seed)
        obs, _ = envs.reset(seed=[seed + i for i in range(num_envs)], options=options)
        out = _vector_episodes(envs, policy, obs, episodes)
    finally:
        envs.close()
    result: dict = {"episodes": episodes, "num_envs": num_envs, "seed": seed}
    for m in METRICS:
        v = np.array(out[m][:episodes], dtype=np.float64)
        result[m] = {
            "mean": float(v.mean()),
            "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "per_episode": v,
        }
    return result


def _vector_episodes(envs: gym.vector.VectorEnv, policy: BatchPolicy, obs: np.ndarray, episodes: int) -> dict:
    """Step ``envs`` from ``obs`` until ``episodes`` episodes finished: their success, return and steps."""
    n = len(obs)
    ret, steps = np.zeros(n), np.zeros(n, dtype=np.int64)
    restarting = np.zeros(n, dtype=bool)  # this step only resets (next-step autoreset)
    out: dict[str, list] = {m: [] for m in METRICS}
    bar = progress(total=episodes, desc="evaluate (vector)")
    while len(out["steps"]) < episodes:
        obs, reward, terminated, truncated, info = envs.step(policy.act_batch(obs))
        live = ~restarting
        ret[live] += reward[live]
        steps[live] += 1
        done = live & (terminated | truncated)
        success = np.asarray(info.get("success", terminated), dtype=bool)
        for i in np.flatnonzero(done):
            out["success"].append(float(success[i]))
            out["return"].append(float(ret[i]))
            out["steps"].append(int(steps[i]))
            bar.update(1)
        ret[done], steps[done] = 0.0, 0
        restarting = done
    bar.close()
    return out


def format_table(name: str, result: dict) -> str:
    """A one-row-per-metric text table."""
    lines = [
        f"{name}: {len(result['seeds'])} seeds x {result['episodes']} episodes",
        f"{'metric':<8} {'mean':>10} {'sd(seeds)':>10}",
    ]
    for m in METRICS:
        lines.append(f"{m:<8} {result[m]['mean']:>10.3f} {result[m]['sd_over_seeds']:>10.3f}")
    return "\n".join(lines)


def _id_listing() -> str:
    """The registered hlmdp ids, for ``evaluate --help``."""
    ids = sorted(i for i in gym.registry if i.startswith("hlmdp/"))
    return "registered ids:\n" + "\n".join(f"  {i}" for i in ids)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = _id_listing()
    p.add_argument("env_id", help="a registered environment id, e.g. hlmdp/FourRooms-v0 (listed below)")
    p.add_argument(
        "--policy",
        default="lmdp",
        choices=("lmdp", "qlearning", "random"),
        help="lmdp: the LMDP controller built from the env's task (no training); qlearning: tabular "
        "Q-learning trained per seed (MuJoCo ids: on the scene's cells); random: uniform actions",
    )
    p.add_argument("--episodes", type=int, default=20, help="evaluation episodes per seed")
    p.add_argument("--seeds", type=int, default=3, help="number of seeds, 0 .. N-1")
    p.add_argument("--train-episodes", type=int, default=1000, help="Q-learning training episodes per seed")
    p.add_argument("--json", default=None, help="write the result as JSON here (default: printed only)")
    p.add_argument(
        "--options",
        default=None,
        help='the task as JSON reset options, e.g. \'{"goal": "corner_bl"}\' (default the env\'s own)',
    )
    p.add_argument(
        "--env-kwargs",
        default=None,
        help="keyword arguments of gymnasium.make as JSON, e.g. '{\"terminate_on_success\": false}' "
        "(dm_control's full-episode benchmark protocol)",
    )
    p.add_argument("--quiet", action="store_true", default=None, help="no progress bars")
    add_backend_arguments(p, what="a MuJoCo LMDP policy's graph sampling")


def _policy_factory(name: str, train_episodes: int, sampling: Backend | None = None) -> PolicyFactoryFn:
    """The policy of ``--policy name`` per seed; ``sampling``: where a MuJoCo LMDP policy's graph is sampled
    (:class:`hlmdp.parallel.Backend`)."""
    if name == "random":
        return lambda env, seed: policies.RandomPolicy(env.action_space)
    if name == "qlearning":
        return lambda env, seed: policies.QLearningPolicy.train(env, episodes=train_episodes, seed=seed)
    if sampling is None or sampling.kind == "serial":
        # the env already holds the evaluation task (evaluate resets it with the options first)
        return lambda env, seed: policies.lmdp_policy(env, seed=seed)

    def lmdp(env: gym.Env, seed: int) -> Policy:
        if isinstance(env.unwrapped.task_description(), MuJoCoTask):  # only these sample a graph
            return policies.lmdp_policy(env, seed=seed, graph_overrides={"backend": sampling})
        return policies.lmdp_policy(env, seed=seed)

    return lmdp


def _options(text: str | None, flag: str = "--options") -> dict | None:
    if text is None:
        return None

    def no_nan(name: str) -> float:
        raise ValueError(f"{flag} must hold finite numbers, got {name}")

    try:
        opts = json.loads(text, parse_constant=no_nan)  # json takes NaN and Infinity unless told not to
    except json.JSONDecodeError as err:
        raise ValueError(f"{flag} must be a JSON object: {err}") from None
    if not isinstance(opts, dict):
        raise ValueError(f"{flag} must be a JSON object, got {text!r}")
    steps = opts.get("max_episode_steps")  # gymnasium's TimeLimit takes any number and truncates at once
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise ValueError(f"{flag}: max_episode_steps must be an integer >= 1, got {steps!r}")
    return opts


def _env_for(
    policy: str, env_id: str, options: dict | None, env_kwargs: dict | None = None
) -> tuple[str | gym.Env, bool]:
    """The env to evaluate in (and whether it is ours to close): MuJoCo ids under Q-learning get cells."""
    if policy == "qlearning" and (env_id in MUJOCO_ENV_IDS or env_id in DMC_ENV_IDS):
        env = gym.make(env_id, **(env_kwargs or {}))
        try:
            return CellActionEnv.for_env(env, options=options), True
        except BaseException:
            env.close()
            raise
    return env_id, False


def _check_id(env_id: str) -> None:
    """``ValueError`` (gymnasium's message, plus where to look) unless ``env_id`` is registered."""
    try:
        gym.spec(env_id)
    except gym.error.Error as err:
        raise ValueError(
            f"{err} (registered hlmdp ids: {', '.join(sorted(i for i in gym.registry if i.startswith('hlmdp/')))})"
        ) from None


EPISODE_BYTES = 256  # the per-episode results evaluate keeps (success, return, steps, per-seed rows)


def _check_counts(args: argparse.Namespace) -> None:
    """``--episodes``, ``--seeds``, ``--train-episodes`` are counts ``>= 1``, and their results fit in memory."""
    for flag in ("episodes", "seeds", "train_episodes"):
        value = getattr(args, flag)
        if value < 1:
            raise ValueError(f"--{flag.replace('_', '-')} must be >= 1, got {value}")
    need, have = float(args.episodes) * args.seeds * EPISODE_BYTES, available_memory()
    if have is not None and need > have:
        raise ValueError(
            f"--episodes {args.episodes} x --seeds {args.seeds} episodes need at least {need / 2**30:.3g} GB "
            f"for their results, more than the {have / 2**30:.3g} GB available; use fewer --episodes or --seeds"
        )


def main(args: argparse.Namespace) -> int:
    env = None
    owned = False
    try:
        _check_id(args.env_id)
        _check_counts(args)
        if args.json is not None:  # '' too: an empty path is refused, not ignored
            output_file(args.json, what="--json file")  # before the run, not after it
        options = _options(getattr(args, "options", None))
        env_kwargs = _options(getattr(args, "env_kwargs", None), "--env-kwargs")
        env, owned = _env_for(args.policy, args.env_id, options, env_kwargs)
        sampling = Backend.from_args(args)
        factory = _policy_factory(args.policy, args.train_episodes, sampling)
        result = evaluate(
            env,
            factory,
            episodes=args.episodes,
            seeds=args.seeds,
            options=options,
            env_kwargs=None if owned else env_kwargs,
        )
    except (ValueError, TypeError) as err:
        print(f"hlmdp evaluate: {err}", file=sys.stderr)
        return 2
    finally:
        if owned:
            env.close()
    print(format_table(f"{args.policy} on {args.env_id}", result))
    if args.json:
        extra = {"options": options, "env_kwargs": env_kwargs, "tabular": "CellActionEnv" if owned else None}
        try:
            path = write_json(args.json, {"env_id": args.env_id, "policy": args.policy, **extra, **result})
        except OSError as err:
            print(f"hlmdp evaluate: cannot write --json {args.json!r}: {err}", file=sys.stderr)
            return 2
        print(f"wrote {path}")
    return 0
