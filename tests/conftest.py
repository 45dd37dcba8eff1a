"""Shared fixtures: the real recorded arrivals of the embedded OpenSky sample.

The processed arrivals are cached under the user cache directory (atc_env.datasets.cache_dir),
so after the first run these fixtures cost a few tens of milliseconds per session.
"""

from __future__ import annotations

import pytest

from atc_env.datasets import load_arrivals


@pytest.fixture(scope="session")
def lfpg_arrivals():
    """The complete arrivals at Paris-CDG in the sample (list[Flight], by start time)."""
    return load_arrivals("LFPG")


@pytest.fixture(scope="session")
def lfpo_arrivals():
    """The complete arrivals at Paris-Orly in the sample."""
    return load_arrivals("LFPO")
