"""A stable-baselines3 agent on an ``hlmdp/`` id against the LMDP policy, both through ``hlmdp.evaluate``.

Run it with ``python examples/sb3_vs_lmdp.py`` where stable-baselines3 is installed (``pip install -e
'.[sb3]'``: it pulls torch, several GB with its CUDA libraries); without it the script says so and
evaluates the LMDP policy alone. ``--quick`` trains PPO for 512 steps instead of 20,000 and evaluates 3
episodes per seed. It shows:

1. PPO trained with ``model.learn(total_timesteps=...)`` on ``hlmdp/PointMassOpenMacro-v0`` (one env step
   is one macro-step of the point mass; the goal is the top-right corner);
2. ``evaluate(env_id, model)``: the model itself is the policy (its ``predict(obs, deterministic=True)``);
   no adapter to write;
3. ``evaluate(env_id, lambda env, seed: lmdp_policy(env, seed=seed))``: the LMDP policy, built per seed
   from the env's task with no training episodes, on the same seeds and episodes.
"""

from __future__ import annotations

import argparse
import importlib.util

from hlmdp.evaluate import evaluate
from hlmdp.policies import lmdp_policy

ENV_ID = "hlmdp/PointMassOpenMacro-v0"


def train_ppo(env_id: str, timesteps: int, seed: int):
    """PPO (stable-baselines3's defaults, a small rollout buffer) trained for ``timesteps`` env steps."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", gym.make(env_id), n_steps=256, batch_size=64, seed=seed, verbose=0)
    return model.learn(total_timesteps=timesteps)


def compare(env_id: str, model: object | None, episodes: int, seeds: int) -> dict:
    """Success and steps of ``model`` (anything with ``predict``; None: skipped) and of the LMDP policy."""
    rows = {
        "lmdp": evaluate(
            env_id, lambda env, seed: lmdp_policy(env, seed=seed), episodes=episodes, seeds=seeds
        )
    }
    if model is not None:
        rows["sb3"] = evaluate(env_id, model, episodes=episodes, seeds=seeds)
    for name, res in rows.items():
        print(f"{name:>5}: success {res['success']['mean']:.2f}, steps {res['steps']['mean']:.1f}")
    return rows


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="512 training steps, 3 episodes per seed")
    parser.add_argument("--seed", type=int, default=0, help="PPO's seed")
    args = parser.parse_args(argv)
    timesteps, episodes = (512, 3) if args.quick else (20_000, 20)

    model = None
    if importlib.util.find_spec("stable_baselines3") is None:
        print("stable-baselines3 is not installed (pip install -e '.[sb3]'): evaluating the LMDP policy only")
    else:
        model = train_ppo(ENV_ID, timesteps, args.seed)
        print(f"PPO trained for {timesteps} env steps on {ENV_ID}")
    rows = compare(ENV_ID, model, episodes, seeds=3)
    return {"timesteps": timesteps if model is not None else None, **rows}


if __name__ == "__main__":
    main()
