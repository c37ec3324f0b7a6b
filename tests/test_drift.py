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


def _still_water(**truth_error):
    # a constant current and no wind: Leeway adds no leeway, so every element moves with the current
    # alone and the truth's forecast error shows as bias x time, exactly
    forcing = {"current": "constant", "wind": "constant",
               "constant": {"current_east_mps": 0.05, "current_north_mps": 0.2, "wind_speed_mps": 0.0}}
    if truth_error:
        forcing["truth_error"] = truth_error
    return make_scenario(forcing=forcing, targets={"distance_m": None, "positions": OFFSHORE, "particles": 200},
                         uav={"endurance_s": 3600.0})


def test_truth_error_moves_only_the_truth_and_is_drawn_from_its_own_stream():
    base_sc, err_sc = _still_water(), _still_water(current_sigma_mps=0.15, wind_sigma_mps=2.0)
    base, err = drift.run_leeway(drift.make_instance(base_sc)), drift.run_leeway(drift.make_instance(err_sc))
    inst = drift.make_instance(err_sc)
    (ce, cn), (we, wn) = drift.truth_bias(inst)
    rng = drift.stream(inst.seed, "truth-forcing")  # the documented draw: current first, then wind
    assert np.allclose(rng.normal(0.0, 1.0, 2) * 0.15, [ce, cn]) and np.allclose(rng.normal(0.0, 1.0, 2) * 2.0,
                                                                               [we, wn])
    assert drift.truth_bias(drift.make_instance(base_sc)) == ((0.0, 0.0), (0.0, 0.0))
    again = drift.run_leeway(drift.make_instance(err_sc))
    for k in range(2):
        # the belief keeps the forecast, bit for bit; the truth starts where it was released
        assert np.array_equal(base.east_m[k], err.east_m[k]) and np.array_equal(base.north_m[k], err.north_m[k])
        assert abs(err.truth_east_m[k][0] - base.truth_east_m[k][0]) < 0.01
        assert abs(err.truth_north_m[k][0] - base.truth_north_m[k][0]) < 0.01
        assert abs(err.truth_east_m[k][-1] - base.truth_east_m[k][-1]) > 50.0  # and ends elsewhere
        assert np.array_equal(err.truth_east_m[k], again.truth_east_m[k])  # same seed, same truth
    other = drift.make_instance(err_sc, seed=err_sc.seed + 1)
    assert drift.truth_bias(other) != drift.truth_bias(inst)


def test_truth_error_current_bias_adds_bias_times_time_to_the_truth():
    # the same truth run (same start, same Leeway draws) with and without a current bias: the difference
    # is the bias times the time, the closed form of a constant forecast error
    from cosim import forcing

    sc = _still_water()
    inst = drift.make_instance(sc)
    src = forcing.build(sc)
    starts = [(lat, lon, 0.0, 1) for lat, lon in inst.targets_latlon]
    bias = (0.12, 0.07)  # north-east, away from the coast: nothing strands
    args = (starts, 12345, sc.drift.time_step_s, sc.drift.output_step_s, inst.duration_s)
    lat0, lon0, t_s = drift._leeway(sc, src.biased_readers((0.0, 0.0), (0.0, 0.0)), *args)
    lat1, lon1, _ = drift._leeway(sc, src.biased_readers(bias, (0.0, 0.0)), *args)
    e0, n0 = inst.frame.to_local(lat0, lon0)
    e1, n1 = inst.frame.to_local(lat1, lon1)
    t = t_s - t_s[0]
    for k in range(len(starts)):
        # within the local projection's scale error away from its centre (< 0.5 %) and a metre
        np.testing.assert_allclose(e1[k] - e0[k], bias[0] * t, rtol=0.005, atol=1.0)
        np.testing.assert_allclose(n1[k] - n0[k], bias[1] * t, rtol=0.005, atol=1.0)


def test_truth_error_rejects_a_negative_sigma_naming_the_key():
    from cosim.scenario import ScenarioError

    with pytest.raises(ScenarioError, match="truth_error.current_sigma_mps"):
        _still_water(current_sigma_mps=-0.1)


def test_a_truth_that_strands_holds_its_last_position_to_the_end():
    # OpenDrift ends a run with no active element left; the truth's own run (one element) then stops
    # early, and the truth must still cover the belief's output times, standing where it stranded
    from cosim import forcing

    sc = _still_water()
    inst = drift.make_instance(sc)
    src = forcing.build(sc)
    times_s = drift.run_leeway(inst).times_s
    near_coast = [(53.735, 7.15)]  # just north of Norderney: a 1 m/s southward error beaches it in 1.5 h
    lat, _, t_own = drift._leeway(sc, src.biased_readers((0.0, -1.0), (0.0, 0.0)), [(*near_coast[0], 0.0, 1)], 1,
                                  sc.drift.time_step_s, sc.drift.output_step_s, inst.duration_s)
    assert len(t_own) < len(times_s)  # the case at hand: OpenDrift stopped at the stranding
    east, north = drift.drift_truth(inst, src, near_coast, ((0.0, -1.0), (0.0, 0.0)), times_s,
                                    sc.drift.time_step_s, sc.drift.output_step_s)
    e, n = east[0], north[0]
    assert len(e) == len(times_s) and np.all(np.isfinite(e)) and np.all(np.isfinite(n))
    assert e[-1] == e[-2] and n[-1] == n[-2]  # stood still at the end: stranded
    assert n[-1] < n[0] - 500.0  # it went south, onto the island's beach


def test_truth_error_enters_the_hashes_only_when_on():
    # drift caches and campaign stores made before the option existed must still match with it off
    from cosim.campaign import Variant

    off, on = _still_water(), _still_water(wind_sigma_mps=1.0)
    assert "truth_error" not in drift.forcing_dump(off) and "truth_error" in drift.forcing_dump(on)
    assert drift.cache_key(drift.make_instance(off)) != drift.cache_key(drift.make_instance(on))
    assert Variant(off, "").content_hash != Variant(on, "").content_hash
    assert Variant(off, "").content_hash == Variant(_still_water(wind_sigma_mps=0.0), "").content_hash


def test_truth_error_wind_bias_acts_through_the_leeway_downwind():
    # a wind error the forecast does not know pushes the truth downwind at the object's leeway: a few
    # per cent of the wind speed for a life raft (Allen and Plourde 1999: 2-5 %), jibing aside
    from cosim import forcing

    sc = _still_water()
    inst = drift.make_instance(sc)
    src = forcing.build(sc)
    starts = [(lat, lon, 0.0, 1) for lat, lon in inst.targets_latlon]
    wind = (8.0, 0.0)  # blowing towards the east (the vector, not the meteorological "from")
    args = (starts, 777, sc.drift.time_step_s, sc.drift.output_step_s, inst.duration_s)
    lat0, lon0, t_s = drift._leeway(sc, src.biased_readers((0.0, 0.0), (0.0, 0.0)), *args)
    lat1, lon1, _ = drift._leeway(sc, src.biased_readers((0.0, 0.0), wind), *args)
    e0, n0 = inst.frame.to_local(lat0, lon0)
    e1, n1 = inst.frame.to_local(lat1, lon1)
    t = t_s[-1] - t_s[0]
    for k in range(len(starts)):
        de, dn = e1[k][-1] - e0[k][-1], n1[k][-1] - n0[k][-1]
        assert 0.01 * 8.0 * t < de < 0.08 * 8.0 * t  # downwind, at a leeway of 1-8 % of the wind
        assert abs(dn) < de  # within 45 degrees of downwind: leeway's crosswind part is smaller


def test_a_blind_drift_moves_only_the_truth_out_of_every_footprint():
    """DriftResult.blind: the belief the same arrays, every truth BLIND_OFFSET_M east at every time, the
    original untouched (a cached drift must not go blind for the next caller)."""
    times = np.array([-600.0, 0.0, 600.0])
    e = [np.arange(6.0).reshape(3, 2)]
    n = [np.ones((3, 2))]
    te, tn = [np.array([1.0, 2.0, 3.0])], [np.array([4.0, 5.0, 6.0])]
    res = drift.DriftResult(times, e, n, te, tn)
    blind = res.blind()
    assert blind.east_m[0] is res.east_m[0] and blind.north_m[0] is res.north_m[0]
    assert blind.truth_east_m[0].tolist() == [1.0 + drift.BLIND_OFFSET_M, 2.0 + drift.BLIND_OFFSET_M,
                                              3.0 + drift.BLIND_OFFSET_M]
    assert blind.truth_north_m[0].tolist() == [4.0, 5.0, 6.0]
    assert res.truth_east_m[0].tolist() == [1.0, 2.0, 3.0]
    assert drift.BLIND_OFFSET_M >= 1e6  # far beyond any footprint's reach (10x the altitude)
