"""planners/__init__.py: the package's public names, loaded on first use from the modules that
own them."""

from __future__ import annotations

import subprocess
import sys

import pytest

import planners


def test_public_names_are_the_owners_objects():
    from planners.agents.agent import PlannerAgent
    from planners.search import arastar, config, memory, result

    assert planners.plan is arastar.plan and planners.planner_config is arastar.planner_config
    assert planners.heuristic is arastar.heuristic
    assert (
        planners.PlannerConfig is config.PlannerConfig
        and planners.DEFAULT_TOLERANCE is config.DEFAULT_TOLERANCE
    )
    assert planners.PlanResult is result.PlanResult and planners.PassRecord is result.PassRecord
    assert planners.release_search_memory is memory.release_search_memory
    assert planners.PlannerAgent is PlannerAgent
    from planners.agents.cost_to_go import PlannedCostToGo

    assert planners.PlannedCostToGo is PlannedCostToGo
    assert set(planners.__all__) <= set(dir(planners))


def test_unknown_names_are_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'arastar'"):
        planners.arastar  # noqa: B018  (the old module path is gone, no shim)


def test_importing_the_package_loads_nothing_else():
    code = (
        "import sys, planners; "
        "print(sorted(m for m in sys.modules if m.startswith(('planners.', 'numba'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"
