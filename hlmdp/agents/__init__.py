"""Batched learners: many independent runs advance together in numpy (SPEC section 3, Agents).

* :class:`ZLearning` -- flat z-learning on an LMDP (Eqn 2.14, Alg. 1), importance-weighted by default.
* :class:`QLearning` -- tabular epsilon-greedy Q-learning on an :class:`~hlmdp.mdp.ActionMDP` (baseline).
* :class:`OnlineMLMDP` / :class:`DeepMLMDP` -- the online multitask LMDP (Alg. 2) and the deep-hierarchy
  agent (:mod:`hlmdp.agents.online`; imported on first use, since it builds on :mod:`hlmdp.hierarchy`).
* :func:`learning_rate` -- the schedule of Eqn A.5; :class:`Curves` -- learning curves ``(runs, epochs)``.
"""

from typing import Any

from hlmdp.agents.qlearning import QLearning
from hlmdp.agents.zlearning import Curves, ZLearning, learning_rate

__all__ = ["Curves", "DeepMLMDP", "OnlineMLMDP", "QLearning", "ZLearning", "learning_rate"]


def __getattr__(name: str) -> Any:
    if name in ("OnlineMLMDP", "DeepMLMDP"):
        from hlmdp.agents import online

        return getattr(online, name)
    raise AttributeError(f"module 'hlmdp.agents' has no attribute {name!r}")
