"""Shared fixtures: the paper's track and a few standard positions."""

from __future__ import annotations

import os

if "PYTEST_XDIST_WORKER" in os.environ:  # two workers on two cores: one BLAS thread each (before numpy loads), not
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # two threads each spinning for the same cores

import pytest

from railgreen import TrackParameters, paper_track


@pytest.fixture(scope="session")
def track() -> TrackParameters:
    return paper_track()
