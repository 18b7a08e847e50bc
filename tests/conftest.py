"""Suite-wide guard: never test compiled code that no longer matches its source."""

import pytest

from delphis import build_info


def pytest_sessionstart(session):
    stale = build_info.mismatched()
    if stale:
        pytest.exit(f"compiled modules older than their sources or no longer built: {', '.join(stale)}. "
                    "Run ./scripts/setup-venv.sh to rebuild them (./scripts/test does), or set "
                    "DELPHIS_PURE_PYTHON=1 to test the sources.", returncode=4)
