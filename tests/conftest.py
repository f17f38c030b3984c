"""Shared fixtures: a started app on a temporary data dir."""

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings


@pytest.fixture(scope="module")
def live_client(tmp_path_factory):
    """A TestClient whose lifespan has run (store, catalogue, sessions, viewer), shared by a module."""
    with TestClient(create_app(Settings(data_dir=tmp_path_factory.mktemp("data")))) as client:
        yield client
