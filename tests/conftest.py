"""Shared fixtures: the paper's track and a few standard positions."""

from __future__ import annotations

import pytest

from railgreen import TrackParameters, paper_track


@pytest.fixture(scope="session")
def track() -> TrackParameters:
    return paper_track()
