"""Shared fixtures: a started app on a temporary data dir; the test client's host name allowed."""

import os

import pytest
from fastapi.testclient import TestClient

# TestClient sends `Host: testserver`. The default allow-list (loopback names only) is left as it is;
# the tests name their client's host the way a deployment names its own: CONTOUR_TEACH_ALLOWED_HOSTS.
# tests/test_hardening.py checks the default itself, with this variable out of the way.
os.environ.setdefault("CONTOUR_TEACH_ALLOWED_HOSTS", "localhost,127.0.0.1,::1,testserver")

from app.main import create_app  # noqa: E402
from app.settings import Settings  # noqa: E402


@pytest.fixture(scope="module")
def live_client(tmp_path_factory):
    """A TestClient whose lifespan has run (store, catalogue, sessions, viewer), shared by a module."""
    with TestClient(create_app(Settings(data_dir=tmp_path_factory.mktemp("data")))) as client:
        yield client
