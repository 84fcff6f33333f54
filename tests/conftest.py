import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")
# Where pytest-xdist runs several workers, each worker and every drivex process its tests start gets its share of
# the cores (one each on two): OpenMP would give each every core, and threads that outnumber the cores spin at
# barriers while their partners wait for one (an explain ran 5x slower so).
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _WORKERS > 1:
    _CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    os.environ.setdefault("OMP_NUM_THREADS", str(max(1, _CORES // _WORKERS)))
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
