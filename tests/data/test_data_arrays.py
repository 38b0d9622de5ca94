import math

import numpy as np
import pytest

from benchmark.data import SceneError, scene_to_arrays
from data_scenes import ORIGIN, blank_scene, put_lane, put_pedestrian, put_polygon, put_vehicle, set_light


def test_scene_becomes_arrays_on_the_step_grid():
    scene = blank_scene("arr")
    put_vehicle(scene, 24, 30, 1.0, 2.0, yaw=0.5, v=(1.0, 2.0), a=(0.1, 0.2), length=5.0, width=2.2)
    put_vehicle(scene, 24, 20, 3.0, 4.0)  # listed after 30 at the prediction time
    put_vehicle(scene, 30, 20, 5.0, 4.0)
    put_pedestrian(scene, 24, 7, -1.0, 0.0, v=(0.0, -1.5))
    put_lane(scene, [(0, 0), (1, 0), (2, 1)], max_velocity=8.33, gives_way=True, main=4)
    put_lane(scene, [(5, 5), (6, 6)], left=2, right=3)
    cw = scene.path_graph.crosswalks.add()
    put_polygon(cw.geometry, [(0, 0), (1, 0), (1, 1)])
    rule = cw.control_rules.add(movement_type=1)
    rule.sections.add(id=4, state=1)
    put_polygon(scene.path_graph.road_polygons.add().geometry, [(0, 0), (9, 0), (9, 9), (0, 9)])
    set_light(scene, 4, 4, steps=[24])
    scene.prediction_requests.add(track_id=20, trajectory_tags=[0, 9])

    a = scene_to_arrays(scene)
    v = a.vehicles
    assert v.ids.tolist() == [20, 30]
    assert np.flatnonzero(v.valid[0]).tolist() == [24, 30] and np.flatnonzero(v.valid[1]).tolist() == [24]
    assert v.order[:, 24].tolist() == [1, 0]  # the file order the renderer draws in
    assert v.position[1, 24].tolist() == [ORIGIN[0] + 1.0, ORIGIN[1] + 2.0]
    assert v.velocity[1, 24].tolist() == [1.0, 2.0] and v.acceleration[1, 24].tolist() == [0.1, 0.2]
    assert v.yaw[1, 24] == 0.5 and v.dimensions[1, 24].tolist() == [5.0, 2.2]
    assert a.pedestrians.yaw[0, 24] == pytest.approx(math.atan2(-1.5, 0.0))
    assert a.ego.valid[0].all() and a.n_future == 25
    assert a.lanes.offsets.tolist() == [0, 3, 5] and a.lanes.row(1).tolist() == [[ORIGIN[0] + 5, ORIGIN[1] + 5],
                                                                                 [ORIGIN[0] + 6, ORIGIN[1] + 6]]
    assert a.lane_max_velocity.dtype == np.float32 and a.lane_gives_way.tolist() == [True, False]
    assert a.lane_sections.tolist() == [[0, 4, 0], [2, 0, 3]]
    assert len(a.crosswalks) == 1 and a.crosswalk_rules.row(0).tolist() == [0]
    assert a.rule_movement.tolist() == [1] and a.rule_sections.row(0).tolist() == [[4, 1]]
    assert a.roads.lengths().tolist() == [4]
    assert a.lights.row(24).tolist() == [[4, 4]] and a.lights.row(0).shape == (0, 2)
    assert a.request_track_ids.tolist() == [20]
    assert np.flatnonzero(a.request_tags[0]).tolist() == [0, 9]
    assert a.scene_tags == {"day_time": "_kUnusedDayTime", "season": "_kUnusedSeason", "track": "Moscow",
                            "sun_phase": "_kUnusedDaylight", "precipitation": "kNoPrecipitation"}


def test_a_track_twice_in_one_step_is_an_error():
    scene = blank_scene("dup")
    put_vehicle(scene, 30, 8, 0.0, 0.0)
    put_vehicle(scene, 30, 8, 1.0, 0.0)
    with pytest.raises(SceneError, match=r"scene 'dup', track 8: vehicle track appears twice at future step 5"):
        scene_to_arrays(scene)


def test_unknown_tag_value_is_an_error():
    scene = blank_scene("tags")
    scene.prediction_requests.add(track_id=1, trajectory_tags=[12])
    with pytest.raises(SceneError, match=r"track 1: trajectory_tags \[12\] has a value outside TrajectoryTag"):
        scene_to_arrays(scene)
