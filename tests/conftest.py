"""Shared pytest configuration: deterministic Hypothesis profile, artifact folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("fluxcal", max_examples=60, deadline=None, derandomize=True)
settings.load_profile("fluxcal")

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    """Folder for test artifacts kept after the run (screenshots, figures)."""
    d = Path(os.environ.get("FLUXCAL_ARTIFACTS", ROOT / "artifacts"))
    d.mkdir(parents=True, exist_ok=True)
    return d
