"""The camera models a keypoint head is trained against: their poses as MuJoCo places the cameras, and projections
that land on the objects in real rendered frames."""

import mujoco
import numpy as np

from rapolicy_ray.envs import EnvConfig, make_env
from rapolicy_ray.envs.cameras import camera_models, project
from rapolicy_ray.experts import make_expert


def run_expert(task, steps, seed=300_000):
    env = make_env(task, EnvConfig(image_size=96))
    expert = make_expert(env, seed=seed)
    obs, info = env.reset(seed=seed)
    expert.reset(seed)
    for _ in range(steps):
        obs, _, _, _, info = env.step(expert.act())
    return env, obs, info


def pixel(image, xy):
    """The 3 x 3 pixels around image coordinates xy (-1..1 at the edges)."""
    col, row = np.floor((np.asarray(xy) + 1) / 2 * image.shape[0]).astype(int)
    return image[row - 1:row + 2, col - 1:col + 2].reshape(-1, 3).mean(0)


def test_the_wrist_cameras_pose_from_the_proprio_is_where_mujoco_puts_it():
    env, obs, _ = run_expert("plug-charger", 15)
    models, data = camera_models(env.sim.model), env.sim.data
    wrist = mujoco.mj_name2id(env.sim.model, mujoco.mjtObj.mjOBJ_CAMERA, "wrist")
    # A point one metre in front of the camera (along its -z, as MuJoCo holds it) projects to the image centre.
    ahead = data.cam_xpos[wrist] - data.cam_xmat[wrist].reshape(3, 3)[:, 2]
    xy, visible = project(models["wrist"], ahead[None, None], obs["proprio"][None])
    np.testing.assert_allclose(xy[0, 0], [0, 0], atol=1e-3)
    # One a little to the camera's right and up lands right of and above the centre.
    off = ahead + 0.2 * data.cam_xmat[wrist].reshape(3, 3)[:, 0] + 0.1 * data.cam_xmat[wrist].reshape(3, 3)[:, 1]
    xy, _ = project(models["wrist"], off[None, None], obs["proprio"][None])
    assert xy[0, 0, 0] > 0.1 and xy[0, 0, 1] < -0.05 and visible.all()
    behind = data.cam_xpos[wrist] + data.cam_xmat[wrist].reshape(3, 3)[:, 2]
    assert not project(models["wrist"], behind[None, None], obs["proprio"][None])[1].any()
    env.close()


def test_the_charger_and_the_socket_project_onto_their_pixels_in_both_cameras():
    env, obs, _ = run_expert("plug-charger", 10)  # 15 mm from the socket: both in view, the socket not yet covered
    models = camera_models(env.sim.model)
    charger, socket = env.sim.pos("charger"), env.sim.pos("socket") + [0, 0, 0.012]
    for camera, image in (("scene", obs["scene_rgb"]), ("wrist", obs["wrist_rgb"])):
        xy, visible = project(models[camera], np.stack([charger, socket])[None], obs["proprio"][None])
        assert visible.all(), camera
        assert pixel(image, xy[0, 0]).min() > 170, camera  # the charger's white body
        assert pixel(image, xy[0, 1]).max() < 110, camera  # the socket's dark mouth
    env.close()
