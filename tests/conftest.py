import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")
TESTS = Path(__file__).parent
sys.path.insert(0, str(TESTS))

FIXTURES = TESTS / "fixtures" / "drive_compat"
REAL_CLIP = TESTS / "data" / "solidWhiteRight.mp4"
#: Real dashcam clips kept beside the repository (``../shared/data/real``, also in CI); see its SOURCES.md.
SHARED_REAL = TESTS.parent.parent / "shared" / "data" / "real"
#: Two of them are damaged at the end: (file, frames the header promises, frames that decode).
DAMAGED_REAL = [("highway_test_small1_header_91_decodes_88.mp4", 91, 88),
                ("highway_test_small2_header_116_decodes_100.mp4", 116, 100)]


@pytest.fixture(scope="session")
def drive_compat() -> dict:
    import json

    return json.loads((FIXTURES / "drive_compat.json").read_text())


@pytest.fixture
def tiny_dada(tmp_path: Path) -> Path:
    from dada_fixture import make_dada

    return make_dada(tmp_path / "dada")
