import os
from collections.abc import Iterator
from pathlib import Path

import av
import pytest
from hub_server import HubServer

from lerobot_rowturn.data.episodes import VERBOSE_ENV

# FFmpeg's own log stays at errors in tests and in the worker processes they start, whatever the shell sets.
os.environ.pop(VERBOSE_ENV, None)
av.logging.set_libav_level(av.logging.ERROR)


@pytest.fixture
def hub_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[HubServer]:
    """A git-backed Hub look-alike on 127.0.0.1 (see ``tests/hub_server.py``): ``.endpoint``, ``.token``."""
    storage: Path = tmp_path_factory.mktemp("hub_storage")
    with HubServer(storage) as hub:
        yield hub
