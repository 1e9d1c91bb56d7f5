"""The LMDP policy on a raw dm_control loop: ``suite.load``, ``env.reset()``, ``env.step(action)``.

Run it with ``python examples/dm_control_raw_loop.py`` (the reacher graph is sampled once, about half a
minute, then loaded from the cache); ``--quick`` runs one 300-step episode instead of three full ones. It
shows:

1. ``MuJoCoLMDPPolicy.for_env(env)`` on the ``Environment`` that ``dm_control.suite.load`` returns: the
   policy plans on a cell graph of the suite's own model, reads the target each step, and hands over to
   a local controller near it (dm_control's full-episode protocol);
2. the loop dm_control users write, with one change: the policy acts on ``hlmdp_observation(env)``
   (``[qpos, qvel, target_x, target_y]`` for reacher), not on dm_control's observation dict;
3. its return against uniformly random actions on the same episodes (dm_control's reward: 1 per step
   with the fingertip inside the target).
"""

from __future__ import annotations

import argparse

import numpy as np
from dm_control import suite

from hlmdp.envs.dm_control_env import hlmdp_observation
from hlmdp.policies import MuJoCoLMDPPolicy


def episode_return(env, act, steps: int | None) -> float:
    """One episode of a raw dm_control loop from ``env.reset()``; ``act(env)`` chooses each action."""
    ts, total, t = env.reset(), 0.0, 0
    while not ts.last() and (steps is None or t < steps):
        ts = env.step(act(env))
        total += ts.reward
        t += 1
    return total


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="one 300-step episode instead of three full ones"
    )
    parser.add_argument("--seed", type=int, default=0, help="dm_control's task seed (initial state, target)")
    args = parser.parse_args(argv)
    episodes, steps = (1, 300) if args.quick else (3, None)

    # 1. dm_control's own environment, seeded as dm_control seeds it; the policy is built from it.
    env = suite.load("reacher", "easy", task_kwargs={"random": args.seed})
    policy = MuJoCoLMDPPolicy.for_env(env, seed=args.seed)
    print(f"reacher-easy: graph {policy.graph.name} ({policy.graph.n} cells), executor {policy.executor}")

    # 2. The raw loop: restart the policy's schedule per episode, act on the hlmdp observation.
    def lmdp(env):
        return policy.act(hlmdp_observation(env))

    returns = []
    for _ in range(episodes):
        policy.new_episode()
        returns.append(episode_return(env, lmdp, steps))

    # 3. Random actions in the actuator range, on the same task seed.
    spec, rng = env.action_spec(), np.random.default_rng(args.seed)
    random_env = suite.load("reacher", "easy", task_kwargs={"random": args.seed})
    random = [
        episode_return(random_env, lambda e: rng.uniform(spec.minimum, spec.maximum), steps)
        for _ in range(episodes)
    ]
    print(f"return per episode: LMDP {np.mean(returns):.1f}, random {np.mean(random):.1f}")
    return {"returns": returns, "random": random, "steps": steps}


if __name__ == "__main__":
    main()
