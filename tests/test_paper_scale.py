"""The paper's protocol at full scale (10,000 particles per target, 2 h): slow, run with `-m slow`."""

import pytest

from cosim import drift, loop, scenario

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name", ["paper-10km", "paper-20km", "paper-30km"])
def test_every_planner_flies_the_same_cloud_within_the_bound(name):
    sc = scenario.load(name)
    inst = drift.make_instance(sc, 5)
    cloud = drift.drift(inst)
    for planner in ["spiral", "boustrophedon", "bnb15", "bnb35", "bnb50"]:
        res = loop.run(sc, planner=planner, instance=inst, drift_result=cloud)
        m = res.metrics
        assert res.drift is cloud  # paired: the same particles for every planner
        assert res.sim_time_s <= sc.uav.endurance_s + 1e-6
        assert m.belief_pos <= m.search_bound + 0.02, (planner, m.belief_pos, m.search_bound)
        assert 0.0 <= m.success_rate <= 1.0
