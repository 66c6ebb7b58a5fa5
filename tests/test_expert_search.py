"""The expert's widened search (docs/expert.md#multi-start-search, issue 8.4).

``scripts/verify_expert_search.py`` compares it with independent optimizers on 40 random
instances (``results/expert_search.md``); these tests pin one instance on which the standard
search ends 14 % above the lowest known minimum, and the search's building blocks.
"""

from __future__ import annotations

import numpy as np
import pytest

from arm_env import ArmParams, sample_task
from arm_env.baselines.adjoint import cost_and_gradient
from arm_env.baselines.expert import (
    DEFAULT_METHODS,
    WIDE_METHODS,
    descent,
    solve_expert,
    solve_experts,
)
from arm_env.baselines.verify import verify_optimality

PARAMS = ArmParams(dt=1e-2)
# reach_state instance 0 of scripts/verify_expert_search.py --quick (seed 7_000_000): the
# standard search ends in J = 375.88 (zero control, DDP), IPOPT and L-BFGS from the wide
# search's plan confirm J = 321.734 (results/expert_search.md)
LOWEST_KNOWN = 321.7338638


@pytest.fixture(scope="module")
def task():
    return sample_task("reach_state", np.random.default_rng([7_000_000, 0, 0]), PARAMS)


def test_wide_search_reaches_the_lower_minimum_the_standard_search_misses(task):
    standard = solve_expert(task, PARAMS, search="standard", cache=False)
    wide = solve_expert(task, PARAMS)
    assert standard.cost > LOWEST_KNOWN * 1.1
    assert wide.cost == pytest.approx(LOWEST_KNOWN, rel=1e-6)
    assert wide.stop_reason in ("expected_decrease", "cost_change")
    check = verify_optimality(wide, "lbfgs", max_iter=2000)
    assert check.relative_improvement <= 1e-6
    assert check.relative_gradient < 1e-5


def test_wide_search_is_deterministic(task):
    a = solve_experts([task], PARAMS)[0]
    b = solve_expert(task, PARAMS)  # cached by the test above, else solved again
    np.testing.assert_array_equal(a.controls, b.controls)
    assert a.start == b.start


def test_descent_iterates_decrease_the_cost(task):
    J0, _ = cost_and_gradient(task, PARAMS, np.zeros((PARAMS.n_steps, 3)))
    its = descent(task, PARAMS, None, (5, 20))
    assert set(its) == {5, 20}
    J5 = cost_and_gradient(task, PARAMS, its[5])[0]
    J20 = cost_and_gradient(task, PARAMS, its[20])[0]
    assert J20 < J5 < J0


def test_search_argument_is_checked_and_selects_the_default_methods(task):
    with pytest.raises(ValueError, match="search"):
        solve_expert(task, PARAMS, search="broad")
    assert WIDE_METHODS != DEFAULT_METHODS
    standard = solve_expert(task, PARAMS, search="standard")
    explicit = solve_expert(task, PARAMS, search="standard", methods=DEFAULT_METHODS)
    assert standard.cost == explicit.cost
