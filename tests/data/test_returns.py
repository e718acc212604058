from __future__ import annotations

import numpy as np

from dgac.data.returns import bootstrap_discounts, discounted_returns_to_go


def test_returns_to_go_three_steps() -> None:
    # G_2 = 3; G_1 = 2 + 0.5 * 3; G_0 = 1 + 0.5 * 2 + 0.25 * 3 (standard gamma^(i-t), not eq. 6's gamma^(T-i)).
    np.testing.assert_array_equal(discounted_returns_to_go(np.array([1.0, 2.0, 3.0]), 0.5), [2.75, 3.5, 3.0])


def test_returns_to_go_undiscounted_is_suffix_sum() -> None:
    np.testing.assert_array_equal(discounted_returns_to_go(np.array([1.0, -2.0, 4.0]), 1.0), [3.0, 2.0, 4.0])


def test_bootstrap_discounts_truncated_and_terminal() -> None:
    np.testing.assert_array_equal(bootstrap_discounts(3, 0.5, terminated=False), [0.125, 0.25, 0.5])
    np.testing.assert_array_equal(bootstrap_discounts(3, 0.5, terminated=True), [0.0, 0.0, 0.0])
