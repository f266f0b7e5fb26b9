"""Fixtures several test files share."""

import os
from pathlib import Path

import pytest


@pytest.fixture
def read_only_dir(tmp_path, monkeypatch):
    """An empty directory of mode 0o555. Root may write into it anyway, so
    for root os.access reports it unwritable as it would to a user: the
    commands' refusal is then tested on every account."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    if os.geteuid() == 0:
        real = os.access

        def access(path, mode, *args, **kw):
            if mode & os.W_OK and Path(path).resolve() == ro.resolve():
                return False
            return real(path, mode, *args, **kw)

        monkeypatch.setattr(os, "access", access)
    yield ro
    ro.chmod(0o755)
