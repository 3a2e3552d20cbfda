"""`sim.robot` states what the robot's MJCF builds."""

import mujoco
import numpy as np
import pytest

from lerobot_rowturn.envs import ROBOT_XML
from lerobot_rowturn.sim import robot


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(ROBOT_XML))


def test_wheel_geometry_matches_the_mjcf(model):
    actuators = [model.actuator(i).name for i in range(model.nu)]
    assert actuators == [name for name, _ in robot.WHEEL_ACTUATORS]
    for name, side in robot.WHEEL_ACTUATORS:
        body = model.body(name)
        y = body.pos[1]
        assert y == pytest.approx(robot.TRACK / 2 if side == "left" else -robot.TRACK / 2)
        assert body.pos[2] == pytest.approx(robot.WHEEL_RADIUS)
        spheres = [
            model.geom_size[g][0]
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == body.id and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        ]
        assert spheres == [pytest.approx(robot.WHEEL_RADIUS)]


def test_velocity_indices_name_the_velocimeter_x_and_gyro_z(model):
    v, omega = robot.velocity_indices(model)
    assert model.sensor(robot.VELOCIMETER).type == mujoco.mjtSensor.mjSENS_VELOCIMETER
    assert model.sensor(robot.GYRO).type == mujoco.mjtSensor.mjSENS_GYRO
    assert (v, omega) == (model.sensor(robot.VELOCIMETER).adr[0], model.sensor(robot.GYRO).adr[0] + 2)


def test_wheel_speeds_are_the_skid_steer_mapping():
    left, rear_left, right, rear_right = robot.wheel_speeds(0.5, 2.0)
    assert left == rear_left and right == rear_right
    assert np.mean([left, right]) * robot.WHEEL_RADIUS == pytest.approx(0.5)
    assert (right - left) * robot.WHEEL_RADIUS / robot.TRACK == pytest.approx(2.0)
    assert robot.side_speed(0.5, 2.0) == pytest.approx(max(abs(left), abs(right)) * robot.WHEEL_RADIUS)
