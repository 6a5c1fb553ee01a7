"""Depth ray directions: identical to the camera rangefinder's, and analytic distances to walls."""

import mujoco
import numpy as np
import pytest

import mjquad  # noqa: F401  (loads the plugin)
from mjquad.quad.controller import quat_to_rotation
from mjquad.quad.depth import min_pool, ray_directions_body
from mjquad.quad.model import DepthCameraConfig, ModelBuildError, build_model, quad_index

SCENE = """
<mujoco>
  <asset><material name="wall"/></asset>
  <worldbody>
    <geom name="front" type="box" pos="4.1 0 1" size="0.1 30 30" material="wall"
          contype="0" conaffinity="0"/>
    <geom name="post" type="box" pos="2 1.2 1.5" size="0.2 0.3 0.4" material="wall"
          contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("camera", [DepthCameraConfig(), DepthCameraConfig(fovy_deg=70, pitch_deg=15)])
def test_directions_equal_the_rangefinder_rays(camera):
    model = build_model(SCENE, camera=camera)
    data = mujoco.MjData(model)
    index = quad_index(model)
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([0.1, -0.05, 0.2]), "xyz")
    data.qpos[index.qpos_slice] = [0.0, 0.0, 1.0, *quat]
    mujoco.mj_forward(model, data)
    sensor = data.sensordata[index.depth_sensor_slice]

    directions_world = ray_directions_body(camera) @ quat_to_rotation(quat).T  # (144, 3)
    origin = data.xpos[index.body_id]
    cast = np.empty(144)
    geom_id = np.empty(144, dtype=np.int32)
    mujoco.mj_multiRay(model, data, origin, directions_world.flatten(), None, 1, index.body_id,
                       geom_id, cast, None, 144, np.inf)
    assert np.abs(np.linalg.norm(directions_world, axis=-1) - 1).max() < 1e-12
    assert cast == pytest.approx(sensor, abs=1e-9)
    assert (geom_id == model.geom("post").id).sum() > 0  # the grid sees both boxes

    # rays on the wall: distance = gap / cos(angle to the wall normal)
    on_wall = geom_id == model.geom("front").id
    expected = (4.0 - origin[0]) / directions_world[on_wall, 0]
    assert sensor[on_wall] == pytest.approx(expected, rel=1e-9)


def test_grid_is_row_major_top_left_first():
    directions = ray_directions_body(DepthCameraConfig(fovy_deg=90)).reshape(12, 12, 3)
    assert directions[0, 0, 1] > 0 and directions[0, 0, 2] > 0  # top-left: left (+y) and up (+z)
    assert directions[11, 11, 1] < 0 and directions[11, 11, 2] < 0
    half = np.degrees(np.arctan2(directions[0, 5:7, 2], directions[0, 5:7, 0]))
    # pixel centres are uniform on the image plane: tan(angle) = (1 - 1/12) tan(fovy / 2)
    assert half == pytest.approx([np.degrees(np.arctan(11 / 12))] * 2, abs=1e-9)


def test_min_pool_gives_4x4_blocks():
    depth = np.arange(144.0)[::-1].reshape(1, 144)
    pooled = min_pool(depth)
    grid = depth.reshape(12, 12)
    assert pooled.shape == (1, 16)
    assert pooled[0, 0] == grid[:3, :3].min() and pooled[0, 15] == grid[9:, 9:].min()


def test_bad_camera_setting_is_a_clear_error():
    with pytest.raises(ModelBuildError, match="fovy_deg' = 200"):
        DepthCameraConfig(fovy_deg=200)
