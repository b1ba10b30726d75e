"""The plant (ebvs_hybrid.servo.plant): the camera twist of joint rates, against the camera's own motion."""

import numpy as np

from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo.plant import Plant


def test_camera_twist_is_the_cameras_motion_for_the_joint_rates(paper51):
    plant = Plant.from_scenario(paper51)
    q, qd = paper51.q0, np.linspace(-0.3, 0.4, paper51.q0.shape[0])
    h = 1e-6  # the body-frame twist that takes the camera from q to q + h qd, per second
    fd = sm.log_pose(sm.inv(plant.wMc(q)) @ plant.wMc(q + h * qd)) / h
    assert np.allclose(plant.camera_twist(q, qd), fd, atol=1e-5)
    # within the limits the twist of the commanded rates is the commanded twist (cJ cJ⁺ = I)
    v = np.array([0.02, -0.01, 0.03, 0.05, -0.02, 0.01])
    assert np.allclose(plant.camera_twist(q, plant.commanded_rates(q, v)), v, atol=1e-9)
