"""Bad arguments to the small helpers of hlmdp.utils are errors that name them."""

import numpy as np
import pytest

from hlmdp.utils import as_generator, smooth


@pytest.mark.parametrize("k", [0, -3, 2.5, True, "10"])
def test_smooth_refuses_a_window_that_is_not_a_positive_integer(k):
    with pytest.raises(ValueError, match=r"k \(the smoothing window\) must be an integer >= 1"):
        smooth(np.arange(5.0), k=k)


def test_smooth_of_window_one_is_the_identity():
    x = np.array([3.0, -1.0, 2.0])
    np.testing.assert_array_equal(smooth(x, k=1), x)


@pytest.mark.parametrize("seed", [-1, np.int64(-7)])
def test_a_negative_seed_is_named(seed):
    with pytest.raises(ValueError, match=r"seed must be a non-negative integer, got -"):
        as_generator(seed)


def test_seeds_still_reproduce():
    assert as_generator(3).random() == as_generator(np.int64(3)).random()
