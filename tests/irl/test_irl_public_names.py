"""irl/__init__.py: the package's public names, loaded on first use; `import irl` and the
command line's parser import no torch."""

from __future__ import annotations

import subprocess
import sys

import pytest

import irl


def test_public_names_are_the_owners_objects():
    from irl import config, costs, maxent, model_folder

    assert (
        irl.load_cost is model_folder.load_cost
        and irl.trained_planner is model_folder.trained_planner
    )
    assert irl.TrainConfig is config.TrainConfig and irl.MaxEntTrainer is maxent.MaxEntTrainer
    assert irl.LearnedCost is costs.LearnedCost
    assert set(irl.__all__) <= set(dir(irl))


def test_unknown_names_are_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'cli'"):
        irl.cli  # noqa: B018  (the old module path is gone, no shim)


def test_the_package_and_the_parser_import_no_torch():
    code = (
        "import sys, irl; from irl.commands.cli import parse; parse(['train', '--out', 'm']); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'torch'))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"
