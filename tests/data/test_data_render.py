import math
from fractions import Fraction

import cv2
import numpy as np
import pytest

from benchmark.data import RasterConfig, SceneRenderer, channel_names, float32_frame, latest_state, scene_to_arrays
from benchmark.data.lights import lane_availability
from benchmark.data.requests import valid_request_mask
from synthetic_scenes import random_scene
from benchmark.formats import shifts_pb2 as pb
from data_scenes import blank_scene, moving_vehicle, put_lane, put_pedestrian, put_polygon, set_light


def _render(scene, track_id, config=RasterConfig()):
    arrays = scene_to_arrays(scene)
    return SceneRenderer(arrays, config).render(latest_state(arrays, track_id))


# ---------------------------------------------------------------- an independent reference renderer
def _reference_lane_availability(lane, states):
    ids = lane.traffic_light_section_ids
    if not (ids.main_section_id or ids.left_section_id or ids.right_section_id):
        return 2.0
    if not (ids.left_section_id or ids.right_section_id):
        st = states.get(ids.main_section_id)
        if st is None or st in (pb.STATE_NOT_WORKING, pb.STATE_DISABLED):
            return 2.0
        if st in (pb.STATE_RED, pb.STATE_RED_YELLOW, pb.STATE_YELLOW):
            return -1.0
        if st in (pb.STATE_GREEN, pb.STATE_BLINKING_GREEN, pb.STATE_BLINKING_RED):
            return 1.0
        if st in (pb.STATE_UNKNOWN, pb.STATE_INVISIBLE):
            return -2.0
        return 0.0
    if states.get(ids.main_section_id) in (pb.STATE_NOT_WORKING, pb.STATE_DISABLED):
        return 2.0
    extra = states.get(ids.left_section_id or ids.right_section_id)
    if extra in (pb.STATE_UNKNOWN, pb.STATE_INVISIBLE):
        return -2.0
    if extra == pb.STATE_DISABLED:
        return -1.0
    if extra in (pb.STATE_ENABLED, pb.STATE_BLINKING_ENABLED):
        return 1.0
    return 0.0


def _f32(value):
    """The float32 nearest to the exact rational ``value`` (ties to the even one), as a Python float.

    Rounding through the nearest float64 is right except when that float64 is exactly halfway between
    two float32 values and the rational is not: then the rational's side decides.
    """
    exact = Fraction(value)
    wide = float(exact)
    near = float(np.float32(wide))
    if wide == near or Fraction(wide) == exact:
        return near
    other = float(np.nextafter(np.float32(near), np.float32(math.copysign(math.inf, wide - near))))
    if wide != (near + other) / 2:
        return near
    return max(near, other) if exact > Fraction(wide) else min(near, other)


def _official_product(row, x, y):
    """One row (m0, m1, m3) of the official float32 product with (x, y, 0, 1), accumulated in order with
    fused multiply-adds: fl(fl(m1 y + fl(m0 x)) + m3), each rounding exact here (fractions)."""
    m0, m1, m3 = (Fraction(v) for v in row)
    x, y = Fraction(_f32(x)), Fraction(_f32(y))
    return _f32(Fraction(_f32(m1 * y + Fraction(_f32(m0 * x)))) + m3)


def _reference_raster(scene, track_id, size=128, res=1.0, history=0):
    """The raster from its definition: per channel, per object, walking the protobuf scene.

    Coordinates follow the official float32 arithmetic (Shifts ``utils/transform.py``): the frame
    matrix rounded once to float32, the raster matrix its float32 product with the scale and the shift,
    points and vectors through one float32 product each, pixels ``round(fl(p - 0.5))``.
    """
    state = latest_state(scene_to_arrays(scene), track_id)
    (px0, py0), h = state.position, state.heading
    c, s = math.cos(h), math.sin(h)
    frame = [[_f32(c), _f32(s), _f32(-(c * px0 + s * py0))], [_f32(-s), _f32(c), _f32(s * px0 - c * py0)]]
    k = Fraction(_f32(1 / res))
    shift = Fraction(size, 2)
    raster = [[_f32(k * Fraction(m)) for m in row[:2]] + [_f32(Fraction(_f32(k * Fraction(row[2]))) + shift)]
              for row in frame]

    def pix(x, y):
        return [round(_f32(Fraction(_official_product(row, x, y)) - Fraction(1, 2))) for row in raster]

    def rot(x, y):
        return tuple(_f32(Fraction(_official_product(row, x, y)) - Fraction(row[2])) for row in frame)

    def box(t, yaw):
        l, w = t.dimensions.x / 2, t.dimensions.y / 2
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([pix(t.position.x + dx * c - dy * s, t.position.y + dx * s + dy * c)
                         for dx, dy in ((l, w), (l, -w), (-l, -w), (-l, w))], np.int32)

    n = history + 1
    fm = np.zeros((9 * n + 8, size, size), np.float32)
    for k, step in enumerate(range(24 - history, 25)):
        vehicles = list(scene.past_vehicle_tracks[step].tracks) + [scene.past_ego_track[step]]
        for ch in range(6):
            for t in vehicles:
                vel = rot(t.linear_velocity.x, t.linear_velocity.y)
                acc = rot(t.linear_acceleration.x, t.linear_acceleration.y)
                value = (1.0, vel[0], vel[1], acc[0], acc[1], t.yaw)[ch]
                cv2.fillPoly(fm[6 * k + ch], [box(t, t.yaw)], value, lineType=cv2.LINE_AA)
        for ch in range(3):
            for t in scene.past_pedestrian_tracks[step].tracks:
                vel = rot(t.linear_velocity.x, t.linear_velocity.y)
                value = (1.0, vel[0], vel[1])[ch]
                yaw = math.atan2(t.linear_velocity.y, t.linear_velocity.x)
                cv2.fillPoly(fm[6 * n + 3 * k + ch], [box(t, yaw)], value, lineType=cv2.LINE_AA)
    m = fm[9 * n :]
    lights = scene.traffic_lights[-1].sections
    states = {s.id: s.state for s in lights}
    pairs = {(s.id, s.state) for s in lights}
    graph = scene.path_graph
    crosswalks = [np.array([pix(p.x, p.y) for p in c.geometry.points], np.int32) for c in graph.crosswalks]
    if crosswalks:
        cv2.fillPoly(m[0], crosswalks, 1.0, lineType=cv2.LINE_AA)
        groups = {}
        for c, poly in zip(graph.crosswalks, crosswalks):
            value = 2.0 if not c.control_rules else (-1.0 if any(
                r.movement_type != pb.MOVEMENT_FORBIDDEN and all((s.id, s.state) in pairs for s in r.sections)
                for r in c.control_rules) else 1.0)
            groups.setdefault(value, []).append(poly)
        for value, polys in groups.items():
            cv2.fillPoly(m[1], polys, value, lineType=cv2.LINE_AA)
    lanes = [np.array([pix(p.x, p.y) for p in lane.centers], np.int32) for lane in graph.lanes]
    groups, speeds = {}, {}
    for lane, pts in zip(graph.lanes, lanes):
        groups.setdefault(_reference_lane_availability(lane, states), []).append(pts)
        speeds.setdefault(lane.max_velocity, []).append(pts)
    for value, group in groups.items():
        cv2.polylines(m[2], group, False, value, 1, cv2.LINE_AA)
    for pts in lanes:
        for i in range(1, len(pts)):
            p1, p2 = (int(pts[i - 1][0]), int(pts[i - 1][1])), (int(pts[i][0]), int(pts[i][1]))
            cv2.line(m[3], p1, p2, math.atan2(p2[1] - p1[1], p2[0] - p1[0]), 1, cv2.LINE_AA)
    if lanes:
        cv2.polylines(m[4], lanes, False, 1.0, 1, cv2.LINE_AA)
    priority = [pts for lane, pts in zip(graph.lanes, lanes) if lane.gives_way_to_some_lane]
    if priority:
        cv2.polylines(m[5], priority, False, 1.0, 1, cv2.LINE_AA)
    for speed, group in speeds.items():
        cv2.polylines(m[6], group, False, speed / 15.0, 1, cv2.LINE_AA)
    roads = [np.array([pix(p.x, p.y) for p in r.geometry.points], np.int32) for r in graph.road_polygons]
    if roads:
        cv2.fillPoly(m[7], roads, 1.0, lineType=cv2.LINE_AA)
    return fm


def test_fused_multiply_add_rounds_once():
    rng = np.random.default_rng(3)
    a = (rng.normal(size=3000) * 1000).astype(np.float32)
    b = rng.normal(size=3000).astype(np.float32)
    c = np.concatenate([(rng.normal(size=1500) * 5000), -(a[1500:].astype(np.float64) * b[1500:])]).astype(np.float32)
    # exact a b + c just below a float32 tie: rounding through float64 lands on the tie and goes up
    a = np.append(a, np.float32(1 + 2.0**-23))
    b = np.append(b, np.float32(2.0**-24 * (1 - 2.0**-23)))
    c = np.append(c, np.float32(1 + 2.0**-23))
    expected = [_f32(Fraction(float(x)) * Fraction(float(y)) + Fraction(float(z))) for x, y, z in zip(a, b, c)]
    got = float32_frame.fma32(a, b, c)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, np.array(expected, dtype=np.float32))
    assert got[-1] == np.float32(1 + 2.0**-23) != np.float32(a[-1].astype(np.float64) * b[-1] + c[-1])


def test_vector_channels_carry_the_float32_spacing_of_the_frame():
    # the official vectors are (R v + t) - t in float32: multiples of the float32 spacing near |t|
    scene = random_scene(np.random.default_rng(4), "far", n_vehicles=12, n_lanes=5)  # near (1e4, 2e4) m
    arrays = scene_to_arrays(scene)
    track = int(arrays.request_track_ids[valid_request_mask(arrays)][0])
    state = latest_state(arrays, track)
    raster = SceneRenderer(arrays).render(state)
    shift = np.abs(float32_frame.frame_matrix(state.position, state.heading)[:, 2])
    assert np.spacing(shift.max()) >= 2.0**-10  # |t| of some 1e4 m
    occupied = raster[0] > 0
    for channel, row in ((1, 0), (2, 1), (3, 0), (4, 1)):  # velocity x, y, acceleration x, y
        values = raster[channel][occupied].astype(np.float64)
        assert np.all(np.mod(values, np.spacing(shift[row]) / 2) == 0), channel  # half: a binade below |t|
    assert len(np.unique(raster[1][occupied])) > 3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_renderer_equals_the_reference_pixel_for_pixel(seed):
    scene = random_scene(np.random.default_rng(seed), f"r{seed}", n_vehicles=10, n_pedestrians=5, n_lanes=30)
    arrays = scene_to_arrays(scene)
    renderer = SceneRenderer(arrays)
    tracks = arrays.request_track_ids[valid_request_mask(arrays)]
    assert len(tracks) >= 5
    for track in tracks:
        ours = renderer.render(latest_state(arrays, int(track)))
        ref = _reference_raster(scene, int(track))
        assert ours.dtype == np.float32 and ours.shape == (17, 128, 128)
        for c, name in enumerate(channel_names(RasterConfig())):
            np.testing.assert_array_equal(ours[c], ref[c], err_msg=f"channel {c} {name}, track {track}")
        assert (ours[0] > 0).any() and (ours[13] > 0).any() and (ours[16] > 0).any()


def test_history_frames_and_other_geometry_equal_the_reference():
    scene = random_scene(np.random.default_rng(5), "hist", n_vehicles=8, n_lanes=20)
    arrays = scene_to_arrays(scene)
    track = int(arrays.request_track_ids[valid_request_mask(arrays)][0])
    config = RasterConfig(height_px=96, width_px=96, resolution_m=0.5, history_steps=2)
    ours = SceneRenderer(arrays, config).render(latest_state(arrays, track))
    assert ours.shape == (9 * 3 + 8, 96, 96) and config.num_channels == 35
    np.testing.assert_array_equal(ours, _reference_raster(scene, track, size=96, res=0.5, history=2))
    assert channel_names(config)[:7] == ["vehicle_occupancy@-3", "vehicle_velocity_x@-3", "vehicle_velocity_y@-3",
                                         "vehicle_acceleration_x@-3", "vehicle_acceleration_y@-3", "vehicle_yaw@-3",
                                         "vehicle_occupancy@-2"]
    assert not np.array_equal(ours[0], ours[12])  # the oldest frame differs from the prediction time


# ---------------------------------------------------------------- hand-placed objects
def test_boxes_land_on_the_expected_pixels_with_their_values():
    scene = blank_scene()
    # the agent heads +y globally; the other vehicle is 10 m ahead of it, same heading
    moving_vehicle(scene, 1, 0.0, 0.0, 0.0, 1.0, length=4.4, width=2.2)
    moving_vehicle(scene, 2, 0.0, 10.0, 0.0, 1.0, length=4.4, width=2.2)
    for s in range(25):
        t = scene.past_vehicle_tracks[s].tracks[1]
        t.linear_velocity.x, t.linear_velocity.y = -1.0, 3.0
        t.linear_acceleration.x = 0.5
    raster = _render(scene, 1)
    expected = np.zeros((128, 128), bool)
    expected[62:66, 61:67] = True  # agent: x' in [-2.2, 2.2] -> cols 61..66, y' in [-1.1, 1.1] -> rows 62..65
    expected[62:66, 71:77] = True  # other: x' in [7.8, 12.2] -> cols 71..76
    np.testing.assert_array_equal(raster[0] == 1.0, expected)
    other = (slice(62, 66), slice(71, 77))
    assert raster[1][other] == pytest.approx(np.full((4, 6), 3.0))  # global (-1, 3) seen from a +y heading
    assert raster[2][other] == pytest.approx(np.full((4, 6), 1.0))
    assert raster[4][other] == pytest.approx(np.full((4, 6), -0.5))  # acceleration (0.5, 0) -> (0, -0.5)
    assert raster[5][other] == pytest.approx(np.full((4, 6), math.pi / 2))  # raw global yaw
    assert raster[1][62:66, 61:67] == pytest.approx(np.full((4, 6), 1.0))  # the agent's own speed


def test_pixel_mapping_rounds_half_to_even_on_a_non_square_raster():
    scene = blank_scene()
    moving_vehicle(scene, 1, 0.0, 0.0, 1.0, 0.0, length=0.1, width=0.1)
    put_lane(scene, [(-1.0, 0.0), (1.0, 0.0)])  # x/res + W/2 - 0.5 = 62.5 .. 64.5 -> cols 62..64
    put_pedestrian(scene, 24, 5, 10.0, -3.0, size=0.2)
    raster = _render(scene, 1, RasterConfig(height_px=64, width_px=128, resolution_m=1.0))
    assert raster.shape == (17, 64, 128)
    assert np.argwhere(raster[13] > 0).tolist() == [[32, 62], [32, 63], [32, 64]]  # row y = 0 -> 31.5 -> 32
    # pedestrian at (10, -3): col 73.5 +- 0.1 -> 73..74, row 28.5 +- 0.1 -> 28..29 (row = y)
    assert np.argwhere(raster[6] > 0).tolist() == [[28, 73], [28, 74], [29, 73], [29, 74]]


def test_lane_direction_values():
    scene = blank_scene()
    moving_vehicle(scene, 1, 0.0, 0.0, 1.0, 0.0, length=0.1, width=0.1)
    put_lane(scene, [(-20, 10), (20, 10)])  # +x
    put_lane(scene, [(-30, -20), (-30, 20)])  # +y: rows grow
    put_lane(scene, [(20, -10), (-20, -10)])  # -x
    raster = _render(scene, 1)
    assert np.unique(raster[12][74, 45:84]).tolist() == [0.0]
    assert np.unique(raster[12][45:84, 34]) == pytest.approx([math.pi / 2])
    assert np.unique(raster[12][54, 45:84]) == pytest.approx([math.pi])
    assert (raster[13][54, 44:85] == 1).all() and raster[15][54, 60] == pytest.approx(1.0)


S = pb.TrafficLightState
MAIN_ONLY = {
    None: 2.0, S.Value("STATE_NOT_WORKING"): 2.0, S.Value("STATE_DISABLED"): 2.0,
    S.Value("STATE_GREEN"): 1.0, S.Value("STATE_BLINKING_GREEN"): 1.0, S.Value("STATE_BLINKING_RED"): 1.0,
    S.Value("STATE_RED"): -1.0, S.Value("STATE_RED_YELLOW"): -1.0, S.Value("STATE_YELLOW"): -1.0,
    S.Value("STATE_UNKNOWN"): -2.0, S.Value("STATE_INVISIBLE"): -2.0,
    S.Value("STATE_ENABLED"): 0.0, S.Value("STATE_BLINKING_ENABLED"): 0.0,  # left open by the official rule
}
WITH_EXTRA = {
    None: 0.0, S.Value("STATE_UNKNOWN"): -2.0, S.Value("STATE_INVISIBLE"): -2.0, S.Value("STATE_DISABLED"): -1.0,
    S.Value("STATE_ENABLED"): 1.0, S.Value("STATE_BLINKING_ENABLED"): 1.0, S.Value("STATE_GREEN"): 0.0,
    S.Value("STATE_RED"): 0.0,
}


@pytest.mark.parametrize("state", list(MAIN_ONLY), ids=lambda s: "absent" if s is None else S.Name(s))
def test_lane_availability_of_a_main_section(state):
    lights = np.array([[7, state]] if state is not None else [[8, 1]], dtype=np.int64).reshape(-1, 2)
    got = lane_availability(np.array([[0, 7, 0], [0, 0, 0]]), lights)
    assert got.tolist() == [MAIN_ONLY[state], 2.0]  # the second lane has no section: unregulated


@pytest.mark.parametrize("state", list(WITH_EXTRA), ids=lambda s: "absent" if s is None else S.Name(s))
def test_lane_availability_of_a_turn_section(state):
    lights = [[7, S.Value("STATE_GREEN")]] + ([[3, state]] if state is not None else [])
    got = lane_availability(np.array([[3, 7, 0], [0, 7, 3]]), np.array(lights, dtype=np.int64))
    assert got.tolist() == [WITH_EXTRA[state]] * 2  # left or right section, same rule
    broken = np.array([[7, S.Value("STATE_NOT_WORKING")]] + lights[1:], dtype=np.int64)
    assert lane_availability(np.array([[3, 7, 0]]), broken).tolist() == [2.0]


def test_rendered_lane_availability_follows_the_light_at_the_prediction_time():
    scene = blank_scene()
    moving_vehicle(scene, 1, 0.0, 0.0, 1.0, 0.0, length=0.1, width=0.1)
    put_lane(scene, [(-20, 10), (20, 10)], main=4)
    put_lane(scene, [(-20, -10), (20, -10)])
    set_light(scene, 4, S.Value("STATE_GREEN"), steps=range(24))
    set_light(scene, 4, S.Value("STATE_RED"), steps=[24])  # only the last step counts
    raster = _render(scene, 1)
    assert np.unique(raster[11][74, 44:85]).tolist() == [-1.0]
    assert np.unique(raster[11][54, 44:85]).tolist() == [2.0]


def test_crosswalk_occupancy_and_availability():
    scene = blank_scene()
    moving_vehicle(scene, 1, 0.0, 0.0, 1.0, 0.0, length=0.1, width=0.1)
    set_light(scene, 6, S.Value("STATE_GREEN"), steps=[24])
    centres = [(-30, 0), (-10, 0), (10, 0), (30, 0)]
    rules = [None, (1, 6, S.Value("STATE_GREEN")), (0, 6, S.Value("STATE_GREEN")), (2, 6, S.Value("STATE_RED"))]
    for (cx, cy), rule in zip(centres, rules):
        cw = scene.path_graph.crosswalks.add()
        put_polygon(cw.geometry, [(cx - 3, cy - 3), (cx + 3, cy - 3), (cx + 3, cy + 3), (cx - 3, cy + 3)])
        if rule is not None:
            movement, section, state = rule
            cw.control_rules.add(movement_type=movement).sections.add(id=section, state=state)
    raster = _render(scene, 1)
    values = [raster[10][64, round(63.5 + cx)] for cx, _ in centres]
    # no rules; allowed rule matching the lights; forbidden rule matching; allowed rule not matching
    assert values == [2.0, -1.0, 1.0, 1.0]
    assert all(raster[9][64, round(63.5 + cx)] == 1.0 for cx, _ in centres)
    assert raster[9].sum() == 4 * 49  # 7 x 7 pixels each


def test_road_polygons_are_one_even_odd_fill():
    scene = blank_scene()
    moving_vehicle(scene, 1, 0.0, 0.0, 1.0, 0.0, length=0.1, width=0.1)
    put_polygon(scene.path_graph.road_polygons.add().geometry, [(-40, -40), (40, -40), (40, 40), (-40, 40)])
    put_polygon(scene.path_graph.road_polygons.add().geometry, [(-10, -10), (10, -10), (10, 10), (-10, 10)])
    raster = _render(scene, 1)
    assert raster[16][64, 64] == 0.0 and raster[16][64, 34] == 1.0  # the inner square is a hole


def test_config_is_validated():
    with pytest.raises(ValueError, match=r"history_steps must be in 0\.\.24; got 25"):
        RasterConfig(history_steps=25)
    with pytest.raises(ValueError, match=r"resolution_m must be > 0"):
        RasterConfig(resolution_m=0)


def test_later_boxes_overwrite_earlier_ones_and_the_ego_comes_last():
    scene = blank_scene()
    moving_vehicle(scene, 1, 0.0, 0.0, 1.0, 0.0, length=0.1, width=0.1)
    moving_vehicle(scene, 9, 10.0, 0.0, 2.0, 0.0, length=6.0, width=2.0, steps=range(24, 50))
    moving_vehicle(scene, 3, 12.0, 0.0, 5.0, 0.0, length=6.0, width=2.0, steps=range(24, 50))  # listed after 9
    ego = scene.past_ego_track[24]
    ego.position.x, ego.position.y = scene.past_vehicle_tracks[24].tracks[0].position.x - 20.0, 20_000.0
    ego.linear_velocity.x = 7.0
    under = scene.past_vehicle_tracks[24].tracks.add()
    under.CopyFrom(scene.past_vehicle_tracks[24].tracks[1])
    under.track_id, under.position.x, under.linear_velocity.x = 4, ego.position.x, 6.0  # where the ego is
    raster = _render(scene, 1)
    # vehicle 9 covers x' 7..13 (cols 70..76), vehicle 3 covers x' 9..15 (cols 72..78)
    assert raster[1][64, 70] == pytest.approx(2.0)
    assert raster[1][64, 74] == pytest.approx(5.0)  # the overlap shows vehicle 3, listed later
    assert raster[1][64, 44] == pytest.approx(7.0)  # vehicle 4 and the ego overlap: the ego is drawn last


def test_render_request_takes_a_request_or_its_state():
    from benchmark.data import extract_request, render_request

    scene = random_scene(np.random.default_rng(9), "one", n_vehicles=3, n_lanes=5)
    arrays = scene_to_arrays(scene)
    track = int(arrays.request_track_ids[valid_request_mask(arrays)][0])
    request = extract_request(arrays, track)
    np.testing.assert_array_equal(render_request(arrays, request), render_request(arrays, request.state))
    np.testing.assert_array_equal(render_request(arrays, request), _reference_raster(scene, track))
