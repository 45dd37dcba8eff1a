"""Shared fixtures: the real recorded arrivals of the embedded OpenSky sample.

The processed arrivals are cached under the user cache directory (atc_env.data.cache.cache_dir),
so after the first run these fixtures cost a few tens of milliseconds per session.
"""

from __future__ import annotations

import signal
from contextlib import contextmanager

import pytest
from hypothesis import settings

from atc_env.data.load import load_arrivals

# Property tests draw the same cases on every run (seeds everywhere): a CI failure can be
# replayed, and a green run is not luck. `--hypothesis-profile=explore` draws fresh cases.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("ci")

# Cases per fuzz test (tests/irl/test_fuzz.py) under each profile: a few hundred in all in CI,
# thousands with `--hypothesis-profile=explore`.
FUZZ_EXAMPLES = {"ci": 150, "explore": 2500}


def fuzz_examples() -> int:
    return FUZZ_EXAMPLES.get(settings.get_current_profile_name(), FUZZ_EXAMPLES["ci"])


HANG_S = (
    120  # a fuzz case still running after this long is a hang (a failure), never a timing assertion
)


@contextmanager
def no_hang(seconds: int = HANG_S):
    """Fail a case that runs longer than `seconds` (SIGALRM: a hang never returns to hypothesis's
    deadline)."""

    def fail(signum, frame):
        raise AssertionError(f"hang: a case ran for more than {seconds} s")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="session")
def lfpg_arrivals():
    """The complete arrivals at Paris-CDG in the sample (list[Flight], by start time)."""
    return load_arrivals("LFPG")


@pytest.fixture(scope="session")
def lfpo_arrivals():
    """The complete arrivals at Paris-Orly in the sample."""
    return load_arrivals("LFPO")


@pytest.fixture(scope="session")
def busy_two(lfpg_arrivals):
    """Two LFPG arrivals airborne together (the second appears later), others replayed: env
    settings."""
    f0 = lfpg_arrivals[1]
    overlap = [i for i, f in enumerate(lfpg_arrivals) if f0.t0 < f.t0 < f0.t1 - 300]
    return {
        "start": f0.t0,
        "agents": (1, overlap[0]),
        "duration": 1800.0,
        "max_cycles": 200,
        "fixed_agents": False,
    }


@pytest.fixture(scope="session")
def finished(tmp_path_factory):
    """A finished quick model folder (tests/quick_training.py), trained once per test process."""
    from irl.commands.options import TrainCommand
    from irl.commands.train import run as train
    from quick_training import QUICK

    out = tmp_path_factory.mktemp("finished") / "model"
    train(TrainCommand(out=out, train=QUICK), quiet=True)
    return out


@pytest.fixture()
def copy(finished, tmp_path):
    """A fresh copy of `finished` for a test that may damage it."""
    import shutil

    target = tmp_path / "model"
    shutil.copytree(finished, target)
    return target
