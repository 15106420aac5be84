"""A user's parts, plugged in by reference only (``MODULE:NAME``): a robot, a teleop device and a VLA.

Deliberately unlike the framework's own: the robot offers only gymnasium's
``step`` (no ``advance``/``observe``, so chunks run step by step), the
operator is a fixed rule instead of the simulated expert, and the policy is
another class with another actor (a plain MLP over the flattened chunk) and
another checkpoint format. ``tests/test_architecture.py`` trains it through
the same Learner on real Ray.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import nn

from rapolicy_ray.envs import make_env

FORMAT = "user-tiny-vla"


class UserRobot:
    """A RobotEnv around the simulation that hides everything but the protocol (envs/robot.py)."""

    #: Episodes begun on any UserRobot of this process (the tests' proof that a factory's robot was used).
    resets = 0

    def __init__(self, task: str, config):
        self._env = make_env(task, config)
        self.observation_space, self.action_space = self._env.observation_space, self._env.action_space
        self.task, self.config, self.max_steps = self._env.task, self._env.config, self._env.max_steps
        self.steps = 0

    def reset(self, *, seed=None, options=None):
        UserRobot.resets += 1
        return self._env.reset(seed=seed, options=options)

    def step(self, action):
        self.steps += 1
        obs, reward, terminated, truncated, info = self._env.step(action)
        return obs, reward, terminated, truncated, {**info, "robot": "user"}

    def close(self):
        self._env.close()


def make_robot(task: str, config) -> UserRobot:
    return UserRobot(task, config)


def make_short_robot(task: str, config):
    """The simulation with 40-step (4-robot-second) episodes: a short run finishes episodes after the learner's first
    publications (tests/test_multinode.py)."""
    return make_env(task, config.replace(max_steps=40))


class EveryFourthDecision:
    """A teleop rule: takes the first step of every fourth decision and holds the arm still (gripper kept)."""

    def __init__(self):
        self.decision, self.first = 0, False

    def reset(self, seed=None):
        self.decision = 0

    def begin_decision(self):
        self.decision += 1
        self.first = True

    def act(self, proposed):
        take, self.first = self.first and self.decision % 4 == 0, False
        if not take:
            return proposed, False
        held = np.zeros_like(proposed)
        held[-1] = proposed[-1]
        return held, True


def make_operator(env, seed: int) -> EveryFourthDecision:
    return EveryFourthDecision()


@dataclass(frozen=True)
class TinyConfig:
    """What the learner reads of an actor's config."""

    flow_steps: int = 1
    input_clip: float = 5.0
    input_std_floor: float = 0.01
    hidden: int = 48


class TinyActor(nn.Module):
    """One MLP from [standardised obs, x, tau] to the clean chunk (x-prediction), Euler-integrated like a flow."""

    def __init__(self, obs_dim: int, chunk_len: int, action_dim: int, config: TinyConfig):
        super().__init__()
        self.config, self.chunk_len, self.action_dim = config, chunk_len, action_dim
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        flat = chunk_len * action_dim
        self.net = nn.Sequential(nn.Linear(obs_dim + flat + 1, config.hidden), nn.Tanh(), nn.Linear(config.hidden, flat))

    def predict_chunk(self, features, proprio, x, tau):
        obs = ((torch.cat([features, proprio], 1) - self.obs_mean) / self.obs_std).clamp(-self.config.input_clip,
                                                                                         self.config.input_clip)
        return self.net(torch.cat([obs, x.flatten(1), tau[:, None]], 1)).view(-1, self.chunk_len, self.action_dim)

    def sample(self, features, proprio, z, steps=None):
        steps = steps or self.config.flow_steps
        x = z
        for k in range(steps):
            tau = torch.full((z.shape[0],), k / steps, dtype=z.dtype, device=z.device)
            a_hat = self.predict_chunk(features, proprio, x, tau)
            x = x + (a_hat - x) / (steps - k)  # the Euler step of the straight flow towards a_hat
        return x

    forward = sample


class TinyVLA:
    """A second VLAPolicy: a fixed random-feature encoder of the state and a TinyActor."""

    def __init__(self, task: str, state_dim: int, chunk_len: int, seed: int = 0, feature_dim: int = 16):
        g = torch.Generator().manual_seed(seed)
        self.task, self.state_dim, self.feature_dim = task, state_dim, feature_dim
        self.chunk_len, self.action_dim, self.camera_size = chunk_len, 5, None
        self.projection = torch.randn(state_dim, feature_dim, generator=g) / state_dim ** 0.5
        self.actor = TinyActor(feature_dim + 11, chunk_len, 5, TinyConfig())

    def encode(self, observations):
        s = torch.as_tensor(np.stack([o["state"] for o in observations]), dtype=torch.float32)
        return torch.tanh(s @ self.projection).numpy()

    def sample(self, features, proprio, z, steps=None):
        with torch.no_grad():
            return self.actor.sample(*(torch.as_tensor(a, dtype=torch.float32) for a in (features, proprio, z)),
                                     steps).numpy()

    def act(self, obs, z, steps=None):
        return self.sample(self.encode([obs]), obs["proprio"][None], z[None], steps)[0]

    def trainable_parameters(self):
        return self.actor.parameters()

    def actor_state_dict(self):
        return self.actor.state_dict()

    def load_actor_state_dict(self, state):
        self.actor.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in state.items()})

    def save(self, directory) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        save_file({**{f"actor.{k}": v.contiguous() for k, v in self.actor.state_dict().items()},
                   "projection": self.projection.contiguous()}, str(d / "tiny.safetensors"))
        (d / "tiny.json").write_text(json.dumps({"format": FORMAT, "task": self.task, "state_dim": self.state_dim,
                                                 "chunk_len": self.chunk_len, "actor": asdict(self.actor.config)}))
        return d

    @classmethod
    def load(cls, directory, task: str | None = None) -> "TinyVLA":
        d = Path(directory)
        meta = json.loads((d / "tiny.json").read_text())
        if task is not None and meta["task"] != task:
            raise ValueError(f"{d} is a {meta['task']} policy, not {task}")
        policy = cls(meta["task"], meta["state_dim"], meta["chunk_len"])
        tensors = load_file(str(d / "tiny.safetensors"))
        policy.projection = tensors.pop("projection")
        policy.actor.load_state_dict({k[len("actor."):]: v for k, v in tensors.items()})
        return policy


def make_str(task: str, config) -> str:
    """A robot factory that returns the wrong kind of object (the bad-input case names it)."""
    return f"not a robot: {task}"


class StrLoader:
    """A policy class whose ``load`` returns the wrong kind of object."""

    @classmethod
    def load(cls, directory, task=None) -> str:
        return "not a policy"
