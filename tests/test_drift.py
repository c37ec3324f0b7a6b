"""OpenDrift Leeway drift: determinism, truth elements, interpolation, cache."""

import numpy as np
import pytest

from cosim import drift
from cosim.scenario import ScenarioError
from conftest import make_scenario


# Two reports well offshore, north of Norderney: no particle is seeded on land (OpenDrift would move
# those to the nearest sea point and shift the cloud's mean).
OFFSHORE = [{"lat_deg": 53.86, "lon_deg": 7.15}, {"lat_deg": 53.84, "lon_deg": 7.30}]


@pytest.fixture(scope="module")
def two_targets():
    sc = make_scenario(targets={"distance_m": None, "positions": OFFSHORE, "particles": 300})
    inst = drift.make_instance(sc)
    return sc, inst, drift.drift(inst)


def test_instance_draws_targets_at_the_distance_at_sea():
    sc = make_scenario(targets={"count": 2, "distance_m": 6000})
    inst = drift.make_instance(sc)
    assert inst.n_targets == 2
    for lat, lon in inst.targets_latlon:
        e, n = inst.frame.to_local(lat, lon)
        assert np.hypot(e, n) == pytest.approx(6000.0, abs=0.5)
        assert not drift.on_land(lat, lon)[0]


def test_count_range_is_drawn_per_seed():
    sc = make_scenario(targets={"count": [1, 2]})
    counts = {drift.make_instance(sc, s).n_targets for s in range(12)}
    assert counts == {1, 2}


def test_belief_and_truth_shapes_and_spread(two_targets):
    sc, inst, res = two_targets
    assert res.n_targets == 2
    for k in range(2):
        assert res.east_m[k].shape == (len(res.times_s), 300)
        assert res.truth_east_m[k].shape == (len(res.times_s),)
        e0, n0 = res.positions(k, 0.0)
        # seeded as a Gaussian of sigma = spread around the reported position
        re, rn = inst.frame.to_local(*inst.targets_latlon[k])
        assert np.std(e0) == pytest.approx(300.0, rel=0.2)
        assert np.hypot(np.mean(e0) - re, np.mean(n0) - rn) < 100.0
    assert res.times_s[0] == pytest.approx(0.0)
    assert res.times_s[-1] >= sc.uav.endurance_s


def test_positions_interpolate_linearly_between_outputs(two_targets):
    _, _, res = two_targets
    t0, t1 = res.times_s[1], res.times_s[2]
    e0, n0 = res.positions(0, t0)
    e1, n1 = res.positions(0, t1)
    em, nm = res.positions(0, 0.25 * t0 + 0.75 * t1)
    assert np.allclose(em, 0.25 * e0 + 0.75 * e1, atol=1e-3)
    assert np.allclose(e0, res.east_m[0][1])
    te0, _ = res.truth(0, t0)
    te1, _ = res.truth(0, t1)
    assert res.truth(0, 0.5 * (t0 + t1))[0] == pytest.approx(0.5 * (te0 + te1))


def test_the_cloud_drifts(two_targets):
    _, _, res = two_targets
    e0, n0 = res.positions(0, 0.0)
    e1, n1 = res.positions(0, res.times_s[-1])
    moved = np.hypot(np.mean(e1) - np.mean(e0), np.mean(n1) - np.mean(n0))
    assert moved > 200.0  # tide + leeway over 2 h


def test_same_seed_same_drift_and_other_seed_differs(two_targets):
    sc, inst, res = two_targets
    again = drift.run_leeway(inst)
    for k in range(2):
        assert np.array_equal(again.east_m[k], res.east_m[k])
        assert np.array_equal(again.truth_north_m[k], res.truth_north_m[k])
    other = drift.run_leeway(drift.Instance(sc, inst.seed + 1, inst.targets_latlon))
    assert not np.array_equal(other.east_m[0], res.east_m[0])


def test_disk_cache_round_trip(two_targets):
    _, inst, res = two_targets
    path = drift.cache_dir() / f"{drift.cache_key(inst)}.npz"
    assert path.is_file()
    loaded = drift.DriftResult.load(path)
    assert np.array_equal(loaded.north_m[1], res.north_m[1])
    assert np.array_equal(loaded.times_s, res.times_s)


def test_explicit_target_on_land_is_an_error():
    sc = make_scenario(targets={"distance_m": None, "positions": [{"lat_deg": 53.596, "lon_deg": 7.206}]})
    with pytest.raises(ScenarioError) as err:
        drift.make_instance(sc)
    assert err.value.key == "targets.positions[0]"
    assert "on land" in err.value.message


def test_cache_key_separates_instances_and_forcing_files(tmp_path):
    sc = make_scenario()
    a = drift.make_instance(sc, 1)
    assert drift.cache_key(a) == drift.cache_key(drift.make_instance(sc, 1))
    assert drift.cache_key(a) != drift.cache_key(drift.make_instance(sc, 2))
    assert drift.cache_key(a) != drift.cache_key(drift.make_instance(sc.with_overrides(targets={"spread_m": 301.0}), 1))
    f = tmp_path / "forcing.nc"
    f.write_bytes(b"x")
    with_file = sc.with_overrides(forcing={"current": "file", "files": [str(f)]})
    k1 = drift.cache_key(drift.Instance(with_file, 1, a.targets_latlon))
    import os

    os.utime(f, ns=(1, 1))  # the file changed
    assert drift.cache_key(drift.Instance(with_file, 1, a.targets_latlon)) != k1


def _reference_bracket(t, t_s):
    """The bracket as it was in numpy: searchsorted on the float64 output times."""
    if t_s <= t[0]:
        return 0, 0.0
    if t_s >= t[-1]:
        return len(t) - 2, 1.0
    i = int(np.searchsorted(t, t_s, side="right")) - 1
    return i, float((t_s - t[i]) / (t[i + 1] - t[i]))


def test_bracket_and_rows_are_the_numpy_interpolation_bit_for_bit():
    rng = np.random.default_rng(2)
    times = np.concatenate([[-600.0], np.arange(0.0, 5401.0, 900.0)])
    e = rng.normal(0.0, 500.0, (len(times), 50)).astype(np.float32)
    n = rng.normal(0.0, 500.0, (len(times), 50)).astype(np.float32)
    res = drift.DriftResult(times, [e], [n], [np.zeros(len(times))], [np.zeros(len(times))])
    probes = np.concatenate([times, times + 1e-9, rng.uniform(-1000.0, 6000.0, 500), [times[-1] + 5.0]])
    for t_s in probes.tolist() + [np.float32(450.5), 900]:
        i, a = res.bracket(t_s)
        assert (i, a) == _reference_bracket(times, t_s) and type(a) is float
        e0, n0, e1, n1 = res.rows(0, i)
        pe, pn = res.positions(0, t_s)
        assert np.array_equal(pe, e[i] + a * (e[i + 1] - e[i]) if a else e[i].astype(float))
        assert np.shares_memory(e0, e) and np.array_equal(e1, e[i + 1]) and np.array_equal(n1, n[i + 1])
    # a new times array is picked up (the list kept for the bracket follows the array)
    res.times_s = times * 2.0
    assert res.bracket(1000.0) == _reference_bracket(times * 2.0, 1000.0)
