import os
from pathlib import Path

import pytest
from hypothesis import settings

from cosim import scenario as _scenario

# Property tests draw the same examples on every run and every machine (a failure is reproduced by running
# the suite again, and a landing is never blocked by an example another run happened to draw), and keep no
# example database in the checkout. `HYPOTHESIS_PROFILE=explore` draws fresh examples, for a hunt.
settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore", database=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

SHARED_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"
TAKEOFF = {"lat_deg": 53.722827, "lon_deg": 7.192965}


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """Tests never read or write the user's drift cache."""
    old = os.environ.get("COSIM_CACHE_DIR")
    os.environ["COSIM_CACHE_DIR"] = str(tmp_path_factory.mktemp("cosim-cache"))
    yield
    if old is None:
        os.environ.pop("COSIM_CACHE_DIR", None)
    else:
        os.environ["COSIM_CACHE_DIR"] = old


def make_scenario(**sections) -> _scenario.Scenario:
    """A small, fast scenario near the paper's takeoff; sections override tables."""
    data = {
        "name": "test",
        "seed": 3,
        "takeoff": dict(TAKEOFF),
        "targets": {"distance_m": 4000, "spread_m": 300, "particles": 400},
        "uav": {"endurance_s": 1800.0},
        "search": {"planner": "spiral"},
    }
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return _scenario.validate(data)
