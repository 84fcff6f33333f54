import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")
TESTS = Path(__file__).parent
sys.path.insert(0, str(TESTS))

FIXTURES = TESTS / "fixtures" / "drive_compat"
REAL_CLIP = TESTS / "data" / "solidWhiteRight.mp4"


@pytest.fixture(scope="session")
def drive_compat() -> dict:
    import json

    return json.loads((FIXTURES / "drive_compat.json").read_text())


@pytest.fixture
def tiny_dada(tmp_path: Path) -> Path:
    from dada_fixture import make_dada

    return make_dada(tmp_path / "dada")
