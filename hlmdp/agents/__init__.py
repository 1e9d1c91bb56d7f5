"""Batched learners: many independent runs advance together in numpy (SPEC section 3, Agents).

* :class:`ZLearning` -- flat z-learning on an LMDP (Eqn 2.14, Alg. 1), importance-weighted by default.
* :class:`QLearning` -- tabular epsilon-greedy Q-learning on an :class:`~hlmdp.mdp.ActionMDP` (baseline).
* :func:`learning_rate` -- the schedule of Eqn A.5; :class:`Curves` -- learning curves ``(runs, epochs)``.
"""

from hlmdp.agents.qlearning import QLearning
from hlmdp.agents.zlearning import Curves, ZLearning, learning_rate

__all__ = ["Curves", "QLearning", "ZLearning", "learning_rate"]
