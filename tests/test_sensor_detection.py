"""Detection models against closed forms, and passes credited once at their best look."""

import math

import numpy as np
import pytest

from cosim.belief import Belief
from cosim.scenario import ScenarioError
from cosim.sensor import (Camera, CameraTTPF, CookieCutter, Detector, InverseCube, Look, PassCredit, Pose,
                          coverage_footprint_fn, default_size_m, make_detection)
from cosim.sensor.detection import INVERSE_CUBE_CUTOFF_P, track_distance_m, ttpf
from cosim.sensor.oracles import lateral_range_integral, pinhole_nadir_pixels
from conftest import make_scenario

FOV_DEG = 53.13


def camera_model(alt_m=100.0, size_m=0.5, res_px=1920, n50=4.0, look=1.0, width_m=None):
    width = width_m if width_m is not None else 2.0 * alt_m * math.tan(math.radians(FOV_DEG) / 2.0)
    return CameraTTPF(FOV_DEG, res_px, size_m, n50, look, alt_m, width)


def p_at(model, alt_m, horizontal_m):
    """The model's probability for a point `horizontal_m` east of an aircraft hovering at alt_m."""
    look = Look(0.0, 0.0, alt_m, 0.0, 0.0)
    return float(model.probability(look, np.array([horizontal_m]), np.array([0.0]))[0])


# --- Closed forms ----------------------------------------------------------------------------------


@pytest.mark.parametrize("w_m", [30.0, 100.0, 740.0])
def test_the_inverse_cube_curve_integrates_to_its_sweep_width(w_m):
    m = InverseCube(w_m)
    assert lateral_range_integral(m.curve) == pytest.approx(w_m, rel=1e-7)
    # the curve actually used is cut where p = 1e-3; its integral is the closed form reported
    r = m.cutoff_m
    assert float(m.curve(np.array([r]))[0]) == pytest.approx(INVERSE_CUBE_CUTOFF_P, rel=1e-9)
    assert float(m.lateral_range_curve(np.array([r * 1.0001]))[0]) == 0.0
    assert m.sweep_width_m() == pytest.approx(lateral_range_integral(m.lateral_range_curve, r), rel=1e-8)
    assert 0.98 * w_m < m.sweep_width_m() < w_m


def test_nadir_pixels_on_target_are_the_pinhole_formula():
    for alt, size, res, fov in [(100.0, 0.5, 1920, FOV_DEG), (250.0, 2.0, 4000, 70.0), (60.0, 0.5, 640, 30.0)]:
        m = CameraTTPF(fov, res, size, 4.0, 1.0, alt, 100.0)
        want = pinhole_nadir_pixels(size, alt, fov, res)
        assert float(m.pixels_on_target(alt, 1.0)) == pytest.approx(want, rel=1e-12)
    # 53.13 deg is 2 atan(1/2): the focal length is the image width, 1920 px; 0.5 m from 100 m is 9.6 px
    assert float(camera_model().pixels_on_target(100.0, 1.0)) == pytest.approx(9.6, rel=1e-4)


def test_the_ttpf_is_one_half_at_n50_and_the_camera_follows_it():
    assert float(ttpf(4.0, 4.0)) == pytest.approx(0.5)
    assert float(ttpf(8.0, 4.0)) == pytest.approx(2.0**4.1 / (1.0 + 2.0**4.1))  # E = 2.7 + 0.7 x 2
    m = camera_model(look=0.8)
    r = math.hypot(100.0, 100.0)  # 100 m out from 100 m up: slant 141 m, incidence 45 deg
    focal_px = 960.0 / math.tan(math.radians(FOV_DEG / 2.0))
    cycles = focal_px * 0.5 * math.sqrt(100.0 / r) / r / 2.0
    assert p_at(m, 100.0, 100.0) == pytest.approx(0.8 * float(ttpf(cycles, 4.0)), rel=1e-12)


def test_camera_pod_falls_with_altitude_and_slant_range_and_rises_with_resolution_and_size():
    m = camera_model()
    by_alt = [p_at(m, h, 0.0) for h in (60.0, 100.0, 150.0, 250.0, 400.0)]
    assert all(a > b for a, b in zip(by_alt, by_alt[1:]))
    by_range = [p_at(m, 100.0, d) for d in (0.0, 30.0, 60.0, 120.0, 250.0)]
    assert all(a > b for a, b in zip(by_range, by_range[1:]))
    by_res = [p_at(camera_model(res_px=r), 150.0, 40.0) for r in (640, 1280, 1920, 3840)]
    assert all(a < b for a, b in zip(by_res, by_res[1:]))
    by_size = [p_at(camera_model(size_m=s), 150.0, 40.0) for s in (0.3, 0.5, 1.0, 2.0)]
    assert all(a < b for a, b in zip(by_size, by_size[1:]))
    # the case: a person at 250 m slant range is far below a raft at nadir
    person_far = p_at(camera_model(size_m=0.5), 100.0, math.sqrt(250.0**2 - 100.0**2))
    raft_nadir = p_at(camera_model(size_m=2.0), 100.0, 0.0)
    assert person_far < 0.05 and raft_nadir > 0.99


def test_the_camera_sweep_width_is_the_integral_of_its_curve():
    for alt, size in [(100.0, 0.5), (250.0, 0.5), (100.0, 2.0), (400.0, 2.0)]:
        m = camera_model(alt_m=alt, size_m=size)
        half = m.width_m / 2.0
        assert m.sweep_width_m() == pytest.approx(lateral_range_integral(m.lateral_range_curve, half), rel=1e-9)
        assert 0.0 < m.sweep_width_m() <= m.width_m
    assert camera_model(size_m=2.0).sweep_width_m() == pytest.approx(camera_model().width_m, rel=1e-3)


def test_cookie_cutter_sweep_width_is_pod_times_footprint():
    assert CookieCutter(0.7, 120.0).sweep_width_m() == pytest.approx(84.0)


# --- One credit per pass, at the best look --------------------------------------------------------


def _fly_pass(model, camera, xs_m, frame_hz, alt_m=100.0, v_mps=18.0, half_len_m=1500.0, heading_north=True,
              belief=None, credit=None, start_index=0):
    """A straight level pass along the north axis over particles at east offsets xs_m (at north 0), with
    the loop's steps: the camera's new coverage, the model's region, the pass credit, the belief update."""
    e = np.asarray(xs_m, dtype=float)
    n = np.zeros_like(e)
    belief = belief or Belief([len(e)])
    credit = credit or PassCredit(len(e))
    fn = coverage_footprint_fn(camera)
    step = v_mps / frame_hz
    ys = np.arange(-half_len_m, half_len_m + step / 2, step) * (1.0 if heading_north else -1.0)
    prev = None
    index = start_index
    for y in ys:
        pose = Pose(0.0, float(y), alt_m, 0.0, 0.0, 0.0 if heading_north else math.pi)
        fp = fn(prev, pose)
        look = Look(0.0, float(y), alt_m, 0.0 if prev is None else prev.east_m,
                    float(y) if prev is None else prev.north_m)
        region = model.region(look) if hasattr(model, "region") else fp.swept
        idx = np.flatnonzero(region.contains(e, n))
        index += 1
        q, _ = credit.credit(index, idx, model.probability(look, e[idx], n[idx]))
        belief.observe(0, idx, q)
        prev = pose
    return belief, credit, index


CAM = Camera(FOV_DEG, FOV_DEG)


@pytest.mark.parametrize("model", [InverseCube(100.0), camera_model(size_m=0.5), camera_model(size_m=2.0, n50=8.0)],
                         ids=["inverse-cube", "camera-person", "camera-raft"])
def test_a_pass_removes_exactly_the_curve_once_however_many_frames_overlap(model):
    xs = np.array([0.0, 3.0, 10.0, 24.5, 40.0, 49.0, 75.0, 150.0, 400.0, 850.0, 1200.0])
    xs = np.concatenate([xs, -xs[1:]])
    want = (1.0 - model.lateral_range_curve(xs)) / len(xs)
    for hz in (2, 10):  # 9 m and 1.8 m between frames: 11 or 55 overlapping frames see a camera particle
        belief, _, _ = _fly_pass(model, CAM, xs, hz)
        np.testing.assert_allclose(belief.weights[0], want, rtol=1e-12, atol=1e-18)
    assert want[0] < want[-1]  # the pass did remove something where the curve says so


def test_a_second_pass_is_a_new_independent_look():
    model = InverseCube(100.0)
    xs = np.array([10.0, 60.0, 150.0, 300.0])
    belief, credit, index = _fly_pass(model, CAM, xs, 2)
    _fly_pass(model, CAM, xs, 2, heading_north=False, belief=belief, credit=credit, start_index=index + 1)
    np.testing.assert_allclose(belief.weights[0], (1.0 - model.lateral_range_curve(xs)) ** 2 / len(xs), rtol=1e-12)


def test_the_truth_is_detected_with_the_curves_probability_per_pass():
    # the truth takes the same conditional draws as the belief: over many passes the detection rate at
    # lateral range x is the curve's p(x) (binomial, 4 sigma)
    model = InverseCube(100.0)
    x = 45.0  # p = 1 - exp(-1e4 / (4 pi 45^2)) = 0.325
    p = float(model.lateral_range_curve(np.array([x]))[0])
    det = Detector(1.0, np.random.default_rng(5))
    hits, passes = 0, 3000
    one = np.zeros(1, dtype=np.int64)
    for k in range(passes):
        credit = PassCredit(1)
        hit = False
        for i, y in enumerate(np.arange(-300.0, 300.0, 9.0)):  # 2 Hz at 18 m/s
            look = Look(0.0, y + 9.0, 100.0, 0.0, y)
            q, _ = credit.credit(i + 1, one, model.probability(look, [x], [0.0]))
            hit = hit or det.draw(float(q[0]))
        hits += hit
    assert abs(hits / passes - p) < 4.0 * math.sqrt(p * (1 - p) / passes)


def test_track_distance_is_to_the_segment():
    look = Look(0.0, 10.0, 100.0, 0.0, 0.0)
    d = track_distance_m(look, np.array([3.0, 0.0, 0.0, 3.0]), np.array([5.0, -4.0, 13.0, 14.0]))
    np.testing.assert_allclose(d, [3.0, 4.0, 3.0, 5.0])


# --- Scenario keys -------------------------------------------------------------------------------


def test_target_size_defaults_from_the_leeway_type():
    assert default_size_m(1) == 0.5 and default_size_m(6) == 0.5  # persons in the water
    assert default_size_m(26) == 2.0 and default_size_m(32) == 2.0  # small life rafts
    assert default_size_m(50) is None  # a fishing vessel: no sourced size here
    sc = make_scenario(targets={"object_type": 1}, search={"detection": {"model": "camera"}})
    m = make_detection(sc, "pointmass")
    assert isinstance(m, CameraTTPF) and m.size_m == 0.5 and m.resolution_px == 1920
    assert m.width_m == pytest.approx(sc.footprint_m)
    sc = make_scenario(targets={"object_type": 50, "size_m": 12.0}, uav={"camera_resolution_px": 4000},
                       search={"detection": {"model": "camera", "n50_cycles": 1.0}})
    m = make_detection(sc, "grid")
    assert (m.size_m, m.resolution_px, m.n50_cycles, m.width_m) == (12.0, 4000, 1.0, sc.search.cell_m)


@pytest.mark.parametrize("sections, key, hint", [
    ({"targets": {"object_type": 50}, "search": {"detection": {"model": "camera"}}}, "targets.size_m", "type 50"),
    ({"search": {"detection": {"model": "camera", "miss_probability": 0.2}}}, "search.detection",
     "miss_probability"),
    ({"search": {"detection": {"model": "cookie-cutter", "sweep_width_m": 300.0}}}, "search.detection",
     "sweep_width_m"),
    ({"search": {"detection": {"model": "radar"}}}, "search.detection.model", "'inverse-cube'"),
    ({"search": {"detection": {"model": "inverse-cube", "sweep_width_m": 0.0}}}, "search.detection.sweep_width_m",
     "greater than 0"),
    ({"uav": {"camera_resolution_px": 8}}, "uav.camera_resolution_px", "16"),
])
def test_bad_detection_keys_name_the_key(sections, key, hint):
    with pytest.raises(ScenarioError) as err:
        make_scenario(**sections)
    assert key in str(err.value) and hint in str(err.value)


def test_overrides_carry_the_other_models_defaults_without_complaint():
    sc = make_scenario(search={"detection": {"model": "inverse-cube", "sweep_width_m": 250.0}})
    cam = sc.with_overrides(search={"detection": {**sc.search.detection.model_dump(), "model": "camera",
                                                  "sweep_width_m": 100.0}})
    assert cam.search.detection.model == "camera"


# --- In the run loop --------------------------------------------------------------------------------


def test_runs_report_the_models_sweep_width_and_the_camera_sees_a_raft_better_than_a_person():
    from cosim import drift, loop

    base = make_scenario(targets={"distance_m": 3000, "spread_m": 300, "particles": 600, "object_type": 1},
                         uav={"endurance_s": 900.0}, search={"detection": {"model": "camera"}})
    inst = drift.make_instance(base)
    cloud = drift.run_leeway(inst).blind()  # no find: both runs fly the same path
    out = {}
    for obj in (1, 26):  # a person in the water, a life raft
        sc = base.with_overrides(targets={"object_type": obj})
        res = loop.run(sc, instance=drift.make_instance(sc), drift_result=cloud)
        s = res.summary()
        assert s["effective_sweep_width_m"] == pytest.approx(make_detection(sc, "grid").sweep_width_m(), abs=1e-3)
        assert s["settings"]["detection"]["model"] == "camera" and s["settings"]["target_size_m"] == default_size_m(obj)
        out[obj] = (res.track["east_m"], s["belief_pos"], s["effective_sweep_width_m"])
    np.testing.assert_array_equal(out[1][0], out[26][0])
    assert out[1][2] < out[26][2] and 0.0 < out[1][1] < out[26][1]


def test_planners_see_the_sweep_width_in_their_limits(monkeypatch):
    from cosim import loop
    from planners.spiral import Spiral

    seen = []
    real = Spiral.plan

    def spy(self, view):
        seen.append((view.limits.sweep_width_m, view.limits.detection_model, view.limits.pod))
        return real(self, view)

    monkeypatch.setattr(Spiral, "plan", spy)
    sc = make_scenario(uav={"endurance_s": 300.0},
                       search={"detection": {"model": "inverse-cube", "sweep_width_m": 60.0}})
    loop.run(sc)
    w = InverseCube(60.0).sweep_width_m()
    # one pass over a 100 m cell with a 60 m sweep width is worth 0.6 of it to the planners, not the whole
    assert seen and all(s == (pytest.approx(w), "inverse-cube", pytest.approx(w / 100.0)) for s in seen)


def test_planning_pod_is_the_cookie_cutters_pod_else_the_coverage_factor_of_one_pass():
    from cosim.loop import planning_pod

    assert planning_pod("cookie-cutter", 0.8, 80.0, 100.0) == 0.8
    assert planning_pod("camera", 1.0, 60.6, 100.0) == pytest.approx(0.606)  # a person in the water at 100 m
    assert planning_pod("camera", 1.0, 242.5, 100.0) == 1.0  # a raft from 400 m: capped, one pass is all
    assert planning_pod("inverse-cube", 1.0, 250.0, 250.0) == 1.0


def test_the_objects_size_is_not_part_of_the_drift_cache_key():
    from cosim import drift

    sc = make_scenario(search={"detection": {"model": "camera"}})
    sized = sc.with_overrides(targets={"size_m": 1.2})
    assert drift.cache_key(drift.make_instance(sc, 1)) == drift.cache_key(drift.make_instance(sized, 1))


def test_the_scenario_offers_exactly_the_registered_models():
    import typing

    from cosim.scenario import Detection
    from cosim.sensor.detection import DETECTION_MODELS, REGISTRY

    assert typing.get_args(Detection.model_fields["model"].annotation) == DETECTION_MODELS == tuple(REGISTRY)
    for name in DETECTION_MODELS:
        keys = {"sweep_width_m": 150.0} if name == "inverse-cube" else {}
        assert make_detection(make_scenario(search={"detection": {"model": name, **keys}}), "jsbsim").name == name
