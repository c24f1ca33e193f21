"""The page folder of `normal` and `lvad` (two netlists' modules), written once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from hemofmu.web.site import write_site

FAST_SCENARIOS = ["normal", "lvad"]


@pytest.fixture(scope="session")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """What `hemofmu web normal lvad --out DIR` writes (modules from the test cache)."""
    folder = tmp_path_factory.mktemp("site")
    write_site(FAST_SCENARIOS, folder)
    return folder
