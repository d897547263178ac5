"""Shared fixtures: the paper's mission as files and values, and a CLI runner."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"


@pytest.fixture(scope="session")
def paper_path() -> Path:
    return MISSIONS / "paper.toml"


@pytest.fixture(scope="session")
def paper_mission(paper_path):
    from ras_mav.mission import load_mission

    return load_mission(paper_path)


@pytest.fixture(scope="session")
def paper_problem(paper_mission):
    return paper_mission.problem


def run_cli(
    *args: str, timeout: float = 120, cwd: Path | None = None
) -> subprocess.CompletedProcess:
    """Run `python -m ras_mav ARGS` as a user would, capturing text output."""
    return subprocess.run([sys.executable, "-m", "ras_mav", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd)
