"""One builder: a run's config -> its env, policy, operator, replay and learner (as Acme's builder).

Every place that needs one of these asks the builder: the concurrent run's
actors and learner workers, the sequential run, the final and periodic
evaluations. A user's robot, teleop device and VLA come in through
``Factories`` (``rapolicy train --env MODULE:FACTORY --operator MODULE:FACTORY
--policy-class MODULE:CLASS``), never by editing the framework.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from ..core.factories import check_reference, resolve
from ..core.spaces import PROPRIO_DIM

if TYPE_CHECKING:
    from ..core.storage import RunRoot
    from .train_config import TrainConfig


#: What a robot factory's and a policy class's ``load`` must return at least (envs/robot.py, policy/policy.py).
ENV_NEEDS = ("reset", "step", "task", "config")
POLICY_NEEDS = ("act", "sample", "encode", "chunk_len", "actor", "save")


def returned(ref: str, what: str, obj, needs: tuple[str, ...], kind: str):
    """``obj`` when it has every attribute of ``needs``; else an error that names the factory and what is missing."""
    missing = [n for n in needs if not hasattr(obj, n)]
    if missing:
        raise ValueError(f"{what} {ref!r} returned a {type(obj).__name__}, not {kind}: it has no "
                         f"{', '.join(missing)}; return one from the factory")
    return obj


@dataclass(frozen=True)
class Factories:
    """Where a run gets its robot, its operator and its policy class: ``MODULE:NAME``, importable on every node."""

    #: ``(task, EnvConfig) -> RobotEnv`` (envs/robot.py). The default is the MuJoCo simulation.
    env: str = "rapolicy_ray.envs:make_env"
    #: ``(env, seed) -> Operator`` (experts/operator.py); None: the simulated operator of ``TrainConfig.operator``.
    operator: str | None = None
    #: A class with ``load(directory, task=None)`` returning a ``VLAPolicy`` (policy/policy.py, docs/POLICY.md).
    policy: str = "rapolicy_ray.policy.policy:Policy"

    def __post_init__(self) -> None:
        check_reference(self.env, "factories.env")
        check_reference(self.policy, "factories.policy")
        if self.operator is not None:
            check_reference(self.operator, "factories.operator")

    def check(self) -> "Factories":
        """Import every reference now: a typo fails before anything is recorded, with the fix."""
        resolve(self.env, "factories.env")
        resolve(self.policy, "factories.policy")
        if self.operator is not None:
            resolve(self.operator, "factories.operator")
        return self


@dataclass(frozen=True)
class Builder:
    """Builds the parts of one run from its ``TrainConfig`` (picklable: Ray actors get it whole)."""

    cfg: "TrainConfig"
    #: An operator factory object instead of ``cfg.factories.operator`` (a device handed in from Python).
    operator_factory: Callable | None = None
    #: The run's root when it is on an object store: a checkpoint of the run that this node lacks is fetched first.
    root: "RunRoot | None" = None

    def policy(self, directory, task: str | None = None):
        """The policy saved in ``directory`` (a checkpoint of the configured policy class); ``task`` is checked."""
        if self.root is not None:  # a rollout actor or train worker on a node without the driver's disk
            directory = self.root.ensure_local(directory)
        ref = self.cfg.factories.policy
        return returned(ref, "factories.policy", resolve(ref, "factories.policy").load(directory, task=task),
                        POLICY_NEEDS, "a VLAPolicy (docs/POLICY.md)")

    def env(self, task: str, policy=None, **env_changes):
        """The robot for ``task``, rendering the cameras only when ``policy`` reads images (``camera_size``);
        ``env_changes`` set other ``EnvConfig`` fields (the value figure's shorter ``max_steps``)."""
        from ..workflows.evaluate import env_config

        ref = self.cfg.factories.env
        return returned(ref, "factories.env", resolve(ref, "factories.env")(task, env_config(policy).replace(**env_changes)),
                        ENV_NEEDS, "a RobotEnv (rapolicy_ray/envs/robot.py)")

    def operator(self, env, seed: int = 0):
        """Who may take over ``env``: the factory given, else the simulated operator of ``cfg.operator``."""
        if self.operator_factory is not None:
            return self.operator_factory(env, seed)
        if self.cfg.factories.operator is not None:
            return resolve(self.cfg.factories.operator, "factories.operator")(env, seed)
        from ..experts.operator import SimulatedOperator

        operator = SimulatedOperator(env, self.cfg.operator, seed=seed)
        if self.cfg.operator.corrections_from is not None:  # a served VLA corrects, the scripted rule decides when
            from ..policy.openpi import OpenPIPolicy, ServedCorrections

            served = OpenPIPolicy(self.cfg.operator.corrections_from, env.task.chunk_len)
            operator.expert = ServedCorrections(operator.expert, served, env)
        return operator

    def recorder(self, env, run_dir, robot_id: int = 0):
        """Whole episodes of robot ``robot_id`` into ``run_dir/episodes/robot-R`` (``record_episodes``), else None."""
        if not self.cfg.record_episodes or run_dir is None:
            return None
        from pathlib import Path

        from ..data.record import EpisodeRecorder

        meta = {"control_hz": round(1.0 / env.config.control_period, 6), "chunk_len": env.task.chunk_len,
                "prompts": list(env.task.prompts), "recorded_by": "rollout", "variant": self.cfg.variant}
        return EpisodeRecorder(Path(run_dir) / "episodes" / f"robot-{robot_id}", env.task.name, env.task.state_dim,
                               meta)

    def replay(self, dims, directory, recover: bool = False, mirror=None):
        """The online and demo buffers of this run, sharded under ``directory`` (``recover``: rebuilt from the
        shards there; ``mirror``: written through to, and fetched back from, a run root on an object store)."""
        from ..replay.buffer import ReplayBuffer

        c = self.cfg
        kwargs = {"shard_rows": c.shard_rows, "capacity": c.replay_capacity, "top_k": c.fastest_successes,
                  "fastest_autonomous": c.fastest_autonomous, "seed": c.seed, "mirror": mirror}
        return ReplayBuffer.recover(directory, dims, **kwargs) if recover else ReplayBuffer(dims, directory, **kwargs)

    def learner(self, policy, device=None):
        """A Learner of ``policy``'s actor (what the VLAPolicy exposes to online learning)."""
        from ..learner.learner import Learner

        return Learner(policy.actor, policy.feature_dim, PROPRIO_DIM, self.cfg.learner, seed=self.cfg.seed,
                       device=device, behaviour=self.cfg.rollout.behaviour)
