from collections.abc import Iterator
from pathlib import Path

import pytest
from hub_server import HubServer


@pytest.fixture
def hub_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[HubServer]:
    """A git-backed Hub look-alike on 127.0.0.1 (see ``tests/hub_server.py``): ``.endpoint``, ``.token``."""
    storage: Path = tmp_path_factory.mktemp("hub_storage")
    with HubServer(storage) as hub:
        yield hub
