"""ManipulationEnv: the gymnasium env shared by all five tasks.

Action (5,), each in [-1, 1]: dx, dy, dz (x ``pos_limit`` m), dyaw (x ``yaw_limit``
rad) of the TCP target per control step, and the gripper command (> 0 closes,
<= 0 opens fully: binary, absolute, as a Franka hand's grasp command). Out-of-range values are clipped and
counted in ``info["clipped"]``; NaN, inf or a wrong shape raise.

Observation (render=True): ``wrist_rgb`` and ``scene_rgb`` (uint8, S x S x 3),
``proprio`` (11: TCP xyz, sin/cos yaw, opening, TCP linear velocity, yaw rate,
opening rate) and ``instruction``. With render=False the images are replaced
by ``state``, the task's privileged state. ``info["privileged"]`` always holds
that state, for experts, the operator and tests.
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np

from ..core.spaces import ACTION_DIM, PROPRIO_DIM
from .config import EnvConfig
from .scene import FINGER_RANGE, FINGERTIP_BELOW_TCP, build_mjcf
from .sim import Sim
from .tasks.base import Task

#: TCP workspace (m); targets outside are clamped, so the hand never leaves the table.
WORKSPACE = np.array([[-0.32, 0.32], [-0.27, 0.27], [FINGERTIP_BELOW_TCP + 0.004, 0.32]])
#: The mocap target never runs further than this ahead of the hand (m): no wind-up
#: when the hand is blocked (pressing on the board, a plug on the socket rim).
MAX_LEAD = 0.012
#: Substep blocks per control step: the mocap target is interpolated over them.
INTERP_BLOCKS = 5
REWARD_SUCCESS = 10.0


class ManipulationEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: Task, config: EnvConfig | None = None, render_mode: str | None = "rgb_array"):
        self.task = task
        self.config = config or EnvConfig()
        self.render_mode = render_mode
        xml = build_mjcf(task.name, task.objects_xml(), timestep=self.config.timestep,
                         extra_contact=task.extra_contact(), assets=task.assets_xml())
        self.sim = Sim(mujoco.MjModel.from_xml_string(xml))
        self.max_steps = self.config.max_steps or task.max_steps
        self._renderer: mujoco.Renderer | None = None
        self._img_bufs: dict[str, np.ndarray] = {}
        s = self.config.image_size
        obs = {
            "proprio": gym.spaces.Box(-np.inf, np.inf, (PROPRIO_DIM,), np.float32),
            "instruction": gym.spaces.Text(max_length=256, min_length=1,
                                           charset=frozenset(gym.spaces.text.alphanumeric) | frozenset(" .,'")),
        }
        if self.config.render:
            obs["wrist_rgb"] = gym.spaces.Box(0, 255, (s, s, 3), np.uint8)
            obs["scene_rgb"] = gym.spaces.Box(0, 255, (s, s, 3), np.uint8)
        else:
            obs["state"] = gym.spaces.Box(-np.inf, np.inf, (task.state_dim,), np.float32)
        self.observation_space = gym.spaces.Dict(obs)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._step = 0
        self._clip_count = 0
        self._target = np.zeros(3)
        self._target_yaw = 0.0

    # -- gymnasium API ------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        prompt = options.get("prompt")
        n = len(self.task.prompts)
        if prompt is None:
            prompt = int(self.np_random.integers(n)) if n > 1 else 0
        elif isinstance(prompt, str):
            if prompt not in self.task.prompts:
                raise ValueError(f"unknown prompt {prompt!r}; valid prompts: {list(self.task.prompts)}")
            prompt = self.task.prompts.index(prompt)
        elif not (0 <= int(prompt) < n):
            raise ValueError(f"prompt index {prompt} out of range; this task has prompts 0..{n - 1}")
        self.task.prompt = int(prompt)
        mujoco.mj_resetData(self.sim.model, self.sim.data)
        self.task.reset(self.sim, self.np_random)
        self.sim.forward()
        self._target = self.sim.tcp
        self._target_yaw = self.sim.tcp_yaw
        self._step = 0
        self._clip_count = 0
        info = self._info(self.task.evaluate(self.sim), clipped=0)
        return self._observe(info["privileged"]), info

    def step(self, action):
        reward, terminated, truncated, info = self.advance(action)
        return self._observe(info["privileged"]), reward, terminated, truncated, info

    def advance(self, action) -> tuple[float, bool, bool, dict]:
        """``step`` without the observation: inside an action chunk only the last step's
        frames are read, and rendering is most of a step's cost."""
        action, clipped = self._check_action(action)
        self._apply(action)
        self._step += 1
        outcome = self.task.evaluate(self.sim)
        reward = REWARD_SUCCESS if outcome.success else 0.0
        terminated = outcome.success or outcome.failure
        truncated = (not terminated) and self._step >= self.max_steps
        return reward, terminated, truncated, self._info(outcome, clipped)

    def observe(self) -> dict:
        """The observation of the current state (what ``step`` would have returned)."""
        return self._observe()

    def render(self):
        frames = self._render_cameras()
        return np.concatenate([frames["scene_rgb"], frames["wrist_rgb"]], axis=1)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- internals ------------------------------------------------------------
    def _check_action(self, action) -> tuple[np.ndarray, int]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (ACTION_DIM,):
            raise ValueError(
                f"action must have shape ({ACTION_DIM},) = (dx, dy, dz, dyaw, gripper), got {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf: {a.tolist()}; actions must be finite values in [-1, 1]")
        clipped = int(np.sum(np.abs(a) > 1.0))
        self._clip_count += clipped
        return np.clip(a, -1.0, 1.0), clipped

    def _apply(self, a: np.ndarray) -> None:
        cfg, sim = self.config, self.sim
        tcp = sim.tcp
        start = self._target.copy()
        goal = np.clip(self._target + a[:3] * cfg.pos_limit, tcp - MAX_LEAD - cfg.pos_limit,
                       tcp + MAX_LEAD + cfg.pos_limit)
        goal = np.clip(goal, WORKSPACE[:, 0], WORKSPACE[:, 1])
        yaw0 = self._target_yaw
        yaw1 = float(np.clip(yaw0 + a[3] * cfg.yaw_limit, -math.pi, math.pi))
        # Binary, as a Franka hand is commanded (grasp / open): a policy's chunk mean between the open and closed
        # modes must not leave the fingers half open on an object. With ``gripper_hysteresis`` h a Schmitt trigger:
        # closed, the fingers open only on a command at or below -h; open, they close only above +h (0: at 0).
        h = cfg.gripper_hysteresis
        sim.set_gripper_target(0.0 if a[4] > (-h if sim.gripper_commanded_closed else h) else 2 * FINGER_RANGE)
        per_block = cfg.substeps // INTERP_BLOCKS
        for k in range(1, INTERP_BLOCKS + 1):
            f = k / INTERP_BLOCKS
            sim.set_mocap(start + f * (goal - start), yaw0 + f * (yaw1 - yaw0))
            n = per_block if k < INTERP_BLOCKS else cfg.substeps - per_block * (INTERP_BLOCKS - 1)
            sim.step(n)
            self.task.after_substeps(sim)
        lead = goal - sim.tcp
        # Anti wind-up: a blocked hand leaves the target at most MAX_LEAD ahead.
        self._target = sim.tcp + np.clip(lead, -MAX_LEAD, MAX_LEAD)
        self._target_yaw = yaw1

    def proprio(self) -> np.ndarray:
        sim = self.sim
        yaw = sim.tcp_yaw
        v = sim.tcp_vel
        return np.array([*sim.tcp, math.sin(yaw), math.cos(yaw), sim.opening, *v, sim.opening_vel],
                        dtype=np.float32)

    def _observe(self, state: np.ndarray | None = None) -> dict:
        """``state``: the privileged state already computed for ``info`` this step, if any."""
        obs = {"proprio": self.proprio(), "instruction": self.task.instruction}
        if self.config.render:
            obs.update({k: v.copy() for k, v in self._render_cameras().items()})
        else:
            obs["state"] = (self.task.privileged_state(self.sim).astype(np.float32) if state is None
                            else state.copy())
        return obs

    def _render_cameras(self) -> dict[str, np.ndarray]:
        s = self.config.image_size
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.sim.model, s, s)
            self._img_bufs = {k: np.empty((s, s, 3), np.uint8) for k in ("wrist_rgb", "scene_rgb")}
            self.task.dirty_textures.clear()  # a new context uploads every texture
        for tex in self.task.dirty_textures:
            # mujoco.Renderer keeps its GL context private; re-uploading needs it.
            mujoco.mjr_uploadTexture(self.sim.model, self._renderer._mjr_context, tex)
        self.task.dirty_textures.clear()
        for cam, key in (("wrist", "wrist_rgb"), ("scene", "scene_rgb")):
            self._renderer.update_scene(self.sim.data, camera=cam)
            self._renderer.render(out=self._img_bufs[key])
        return self._img_bufs

    def _info(self, outcome, clipped: int) -> dict:
        return {
            "task": self.task.name,
            "prompt": self.task.prompt,
            "step": self._step,
            "success": outcome.success,
            "failure": outcome.failure,
            "failure_reason": outcome.reason,
            "privileged": self.task.privileged_state(self.sim).astype(np.float32),
            "clipped": clipped,
            "clip_count": self._clip_count,
            **outcome.extras,
        }
