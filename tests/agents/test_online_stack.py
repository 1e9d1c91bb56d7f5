"""The online agent's in-painting at rounding level (u = p), Eqn 4.6."""

import numpy as np
import pytest

from hlmdp.agents.online import OnlineMLMDP
from hlmdp.domains import ring
from hlmdp.hierarchy import Hierarchy


@pytest.fixture(scope="module")
def ring60():
    lm = ring(60)
    return lm, Hierarchy.build(lm, [20, 6])


def _one_layer(h):
    return Hierarchy(h.layers[:2], h.libraries[:1])


def test_learned_layer_at_z_one_in_paints_nothing(ring60):
    # z^1 = 1 at task start: u = p exactly, so u - p is rounding and no subtask state is preferred
    lm, h = ring60
    s = np.array([3, 17, 29, 44, 58])
    learned = OnlineMLMDP(lm, 5, _one_layer(h), seed=0, higher="learned", nongoal="continue")
    learned.set_task(lm.goal(lm.meta["tasks"]["Q1"]))
    learned.consult(np.arange(5), s)
    np.testing.assert_array_equal(learned.q_T, 0.0)
    # once the non-goal exits are known the same states do prefer subtask states (u != p)
    learned.q_hat[:] = lm.goal(lm.meta["tasks"]["Q1"])
    learned.consult(np.arange(5), s)
    assert np.all(learned.q_T.sum(axis=1) > 0)
