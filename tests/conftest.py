from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Never write into the user's cache from a test."""
    monkeypatch.setenv("DTMGEN_CACHE", str(tmp_path / "cache"))
