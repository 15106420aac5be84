"""The online training job's configuration: frozen dataclasses and named presets."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from ..core.choices import pick, unknown
from ..core.numbers import MAX_SEED
from ..core.wire import WIRE_DTYPES
from ..experts.operator import OperatorConfig
from ..learner.learner import LearnerConfig
from ..policy.critic import CriticConfig
from ..method.losses import LossConfig
from ..objectives import noise_mismatch
from ..policy.config import ActorConfig, Preset
from ..policy.config import PRESETS as POLICY_PRESETS
from ..policy.config import preset as policy_preset
from ..rollout.worker import RolloutConfig
from ..workflows.evaluate import PeriodicEval
from .builder import Factories
from .placement import Placement


@dataclass(frozen=True)
class Budget:
    """When the online phase stops: the first limit reached (None: no limit)."""

    #: Wall-clock minutes of online training.
    online_minutes: float | None = 10.0
    #: Robot minutes (control steps x control period, all robots together).
    robot_minutes: float | None = None
    #: Update groups.
    groups: int | None = None

    def __post_init__(self) -> None:
        for name in ("online_minutes", "robot_minutes", "groups"):
            v = getattr(self, name)
            if v is not None and not (v > 0 and math.isfinite(v)):  # NaN compares false: refused too
                raise ValueError(f"budget {name} must be > 0 and finite (or None for no limit), got {v}")
        if self.online_minutes is None and self.robot_minutes is None and self.groups is None:
            raise ValueError("the budget needs at least one limit: online minutes, robot minutes or groups")

    def text(self) -> str:
        """``"30 robot min"`` / ``"10 wall min or 400 groups"``: the limits, first reached ends it."""
        parts = [f"{self.robot_minutes:g} robot min" if self.robot_minutes else "",
                 f"{self.online_minutes:g} wall min" if self.online_minutes else "",
                 f"{self.groups} groups" if self.groups else ""]
        return " or ".join(p for p in parts if p)


#: ``--set`` sections that edit the policy preset (a Preset's fields), not the TrainConfig.
PRESET_SECTIONS = ("policy", "sft", "pretrain")

#: Fields that were copies of another (issue 41: each value stored once) -> where the one value is now.
MOVED = {"learner.losses.sigma": "rollout.sigma", "learner.losses.gamma_step": "rollout.gamma_step",
         "learner.flow_steps": "rollout.flow_steps"}


def moved(cfg: "TrainConfig", key: str, value) -> None:
    """An old copy's ``key=value`` (a job file's ``--set``, an old run record): nothing when it is the run's value
    (or, for Euler steps, 1 where the rollout uses the actor's own), else refused with the field's new name."""
    from .overrides import parse_at

    new = MOVED[key]
    section, name = new.split(".")
    have = getattr(getattr(cfg, section), name)
    got = parse_at(type(cfg), new, value) if isinstance(value, str) else value
    same = got == have or (name == "flow_steps" and have is None and got == 1)
    if not same:
        raise ValueError(f"{key} is {new} now (one value: the rollout's, which the learner uses too, SPEC §4): "
                         f"set --set {new}={value} instead; this run has {new}={have}")


#: Valid ``TrainConfig.mode`` values.
MODES = ("concurrent", "sequential", "none")


@dataclass(frozen=True)
class SequentialConfig:
    """Round shape of the sequential baseline."""

    #: Episodes collected per round (about a minute of robot time on the single tasks: a batch-online round).
    episodes_per_round: int = 10
    #: Update groups trained per round; None: the round's robot seconds / ``robot_seconds_per_group``, the update-to-
    #: data ratio of the concurrent run, so the two differ only in when the updates happen (40 when free running).
    groups_per_round: int | None = None

    def __post_init__(self) -> None:
        if self.episodes_per_round < 1 or (self.groups_per_round is not None and self.groups_per_round < 1):
            raise ValueError(f"SequentialConfig.episodes_per_round ({self.episodes_per_round}) and groups_per_round "
                             f"({self.groups_per_round}) must be >= 1")

    def groups_for(self, round_robot_s: float, seconds_per_group: float | None) -> int:
        if self.groups_per_round is not None:
            return self.groups_per_round
        return 40 if seconds_per_group is None else max(1, round(round_robot_s / seconds_per_group))


@dataclass(frozen=True)
class TrainConfig:
    """One online RAPolicy run (SPEC §1-§6)."""

    #: Task name.
    task: str = "plug-charger"
    #: Policy preset (rapolicy_ray.policy.config.PRESETS): debug, debug-state, state, state-rel, state-rel-wide or
    #: default.
    policy_preset: str = "default"
    #: When to stop.
    budget: Budget = field(default_factory=Budget)
    #: Learner workers in the TorchTrainer group.
    learner_workers: int = 1
    #: Rollout actors (one per robot or sim process).
    rollout_actors: int = 1
    #: Use GPUs for the learner when the cluster has them.
    use_gpu: bool = False
    #: Ray resources of each rollout actor (default: none, so it runs on any node; a cluster: e.g. {"sim": 1}).
    rollout_placement: Placement = field(default_factory=Placement)
    #: Ray resources of each learner worker (ScalingConfig.resources_per_worker; use_gpu adds 1 GPU).
    learner_placement: Placement = field(default_factory=lambda: Placement(num_cpus=1))
    #: Ray resources of the replay actor (None: the driver's node, where its shards are on disk). Named ones need a
    #: run root on an object store: the replay then outlives its node, coming back on another from the store's shards.
    replay_placement: Placement | None = None
    #: Seconds a robot's actor may go unanswered (its node gone, no other offers its resources) before the run ends
    #: as a budget would, its records kept for a resume (None: wait for ever).
    robot_lost_after_s: float | None = 600.0
    #: How each group's actor is sent to the robots (core/wire.py): "float32" as trained, or "bfloat16", half the
    #: bytes (a VLA's actor of hundreds of millions of parameters; the robot then acts with rounded weights, the run's
    #: final policy and checkpoints stay float32). docs/DEPARTURES.md.
    publish_dtype: str = "float32"
    #: Times Ray restarts a crashed rollout actor (its unfinished episode is dropped and counted).
    rollout_max_restarts: int = 3
    #: Times Ray restarts a crashed ReplayActor (it rebuilds its buffers from the shards on disk).
    replay_max_restarts: int = 3
    #: Learner worker-group failures survived (each restarts from the last checkpoint; Train FailureConfig).
    learner_max_failures: int = 1
    #: Update-group shape, losses and optimiser.
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    #: Rollout noise, pacing.
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    #: The simulated operator's take-over rule (logged; held fixed across variants).
    operator: OperatorConfig = field(default_factory=OperatorConfig)
    #: Rows per sealed replay shard.
    shard_rows: int = 8192
    #: Replay capacity in transitions (None: keep everything).
    replay_capacity: int | None = None
    #: Checkpoint the learner every N update groups.
    checkpoint_every: int = 50
    #: Final evaluation trials per prompt (no exploration noise).
    eval_trials: int = 20
    #: Noise-free evaluation of the newest weights during training, in simulation (concurrent mode).
    periodic_eval: PeriodicEval = field(default_factory=PeriodicEval)
    #: Demos per prompt for the SFT start when no checkpoint is given (None: the paper's 10 / 30).
    sft_demos: int | None = None
    #: Initialise the replay with the SFT start's demonstrations (the five-task setting does; SPEC §2).
    offline_demos: bool = False
    #: Offline demos: a chunk at every this many steps (None: the chunk length, as rollout records; 1: as SFT cuts).
    offline_chunk_stride: int | None = None
    #: The actor of a start made here, instead of the preset's flow actor (None: the preset's; HIL-SERL: Gaussian).
    start_actor: ActorConfig | None = None
    #: SFT steps of a start made here (None: the preset's; 0: a fresh actor, inputs standardised on the demos).
    start_sft_steps: int | None = None
    #: Fastest successful episodes the demo buffer keeps beside the interventions (SPEC §2: 20; HIL-SERL: 0).
    fastest_successes: int = 20
    #: Only successes without a take-over race for that set (variant "fastest-autonomous", docs/DEPARTURES.md);
    #: False: every success (SPEC §2), the operator's fast rescues among them.
    fastest_autonomous: bool = False
    #: Also keep every episode whole (each step's observation, frames if rendered, the executed action, the
    #: operator's mask) in RUN_DIR/episodes/robot-R, a demo directory `rapolicy demos export` reads.
    record_episodes: bool = False
    #: Seed of rollout episodes (episode k of robot r uses seed + 1000 r + k).
    seed: int = 0
    #: Seconds between progress lines and MLflow flushes.
    log_every_s: float = 10.0
    #: "concurrent" (the method), "sequential" (collect-then-train rounds) or "none" (SFT start only).
    mode: str = "concurrent"
    #: The rounds of mode "sequential" (``--set sequential.episodes_per_round=5``).
    sequential: SequentialConfig = field(default_factory=SequentialConfig)
    #: Name of the SPEC §5 variant this config is (rapolicy_ray.config.variants); tags the MLflow run.
    variant: str = "rapolicy"
    #: The paced robot clock (SPEC §8): robot seconds per update group, enforced both ways (None: free running).
    robot_seconds_per_group: float | None = 2.0
    #: Extra wall seconds the learner sleeps after each group: a slower machine on purpose (tests, benchmarks).
    learner_slowdown_s: float = 0.0
    #: The robot, operator and policy class as MODULE:NAME references (config/builder.py; default: the sim).
    factories: Factories = field(default_factory=Factories)
    #: Edits of the policy preset, ``KEY=VALUE`` in order (``train --set policy.actor.hidden=128``, ``sft.``,
    #: ``pretrain.``): the start made here is built with them (``base_preset``).
    preset_overrides: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise unknown("mode", self.mode, MODES)
        pick(POLICY_PRESETS, self.policy_preset, "policy preset")  # fails here, before demos are recorded for it
        self.base_preset()  # an edit of the policy preset that does not apply fails here too, by its key
        if not 0 <= self.seed <= MAX_SEED:
            raise ValueError(f"seed must be an integer in [0, {MAX_SEED}], got {self.seed} (episode k of robot r "
                             "resets with seed + 1000 r + k, a 32-bit reset seed)")
        if self.learner_workers < 1 or self.rollout_actors < 1:
            raise ValueError("learner_workers and rollout_actors must be >= 1")
        if min(self.rollout_max_restarts, self.learner_max_failures, self.replay_max_restarts) < 0:
            raise ValueError("rollout_max_restarts and learner_max_failures must be >= 0, got "
                             f"{self.rollout_max_restarts} and {self.learner_max_failures}")
        positive = [(n, getattr(self, n)) for n in ("shard_rows", "checkpoint_every", "eval_trials", "log_every_s")]
        positive += [(n, v) for n in ("replay_capacity", "sft_demos", "robot_seconds_per_group", "offline_chunk_stride",
                                  "robot_lost_after_s")
                     if (v := getattr(self, n)) is not None]

        if self.publish_dtype not in WIRE_DTYPES:
            raise unknown("publish_dtype", self.publish_dtype, WIRE_DTYPES)
        bad = [f"{n}={v}" for n, v in positive if not v > 0]
        if bad:
            raise ValueError(f"TrainConfig: {', '.join(bad)} must be > 0")
        if self.fastest_successes < 0 or (self.start_sft_steps is not None and self.start_sft_steps < 0):
            raise ValueError(f"TrainConfig.fastest_successes ({self.fastest_successes}) and start_sft_steps "
                             f"({self.start_sft_steps}) must be >= 0")
        if self.learner_slowdown_s < 0:
            raise ValueError(f"TrainConfig.learner_slowdown_s must be >= 0, got {self.learner_slowdown_s}")
        if self.learner.actor_reset_group and self.mode != "concurrent":
            raise ValueError(f"learner.actor_reset_group resets the actor inside the concurrent learner's loop; mode "
                             f"{self.mode!r} has none: set mode concurrent, or actor_reset_group 0")
        if self.learner.actor_average and self.mode != "concurrent":
            raise ValueError(f"learner.actor_average is the weight store's policy of the concurrent loop; mode "
                             f"{self.mode!r} runs the live actor: set mode concurrent, or actor_average 0")
        if self.learner.batch_size % self.learner_workers:
            b = self.learner.batch_size
            raise ValueError(f"batch size {b} is not divisible by {self.learner_workers} learner workers; pick a "
                             f"worker count that divides it: {', '.join(str(d) for d in range(1, b + 1) if b % d == 0)}")

    def check(self) -> "TrainConfig":
        """Checks across sections, once every override is applied (each ``--set`` alone re-validates its field)."""
        self.factories.check()
        noise = noise_mismatch(self.learner.actor_objective, self.rollout.sigma)  # the Learner's own check, early
        if noise:
            raise ValueError(noise)
        return self

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    @property
    def starts_from_sft(self) -> bool:
        """Whether the run starts from an SFT checkpoint of the flow actor: every method but one with a policy of
        its own trained from scratch (HIL-SERL), which makes its start from the same demos in its run directory."""
        return self.start_actor is None or self.start_actor.wraps_flow_base

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        """A config read back from JSON (a run's train_config.json); a record written before a field moved
        (MOVED) loads when its old copy agrees with the one value, and is refused by the field's name otherwise."""
        import copy

        from .overrides import config_from_dict

        data, old = copy.deepcopy(data), {}
        for key in MOVED:
            *path, name = key.split(".")
            section = data
            for p in path:
                section = section.get(p, {}) if isinstance(section, dict) else {}
            if isinstance(section, dict) and name in section:
                old[key] = section.pop(name)
        cfg = config_from_dict(cls, data)
        for key, value in old.items():
            moved(cfg, key, value)
        return cfg

    def with_overrides(self, assignments) -> "TrainConfig":
        """This config with ``--set KEY=VALUE`` assignments applied in order: keys of PRESET_SECTIONS edit the
        policy preset (kept in ``preset_overrides``: a resume makes the same start), the rest this config."""
        from .overrides import apply_overrides

        edits = [a for a in assignments if a.partition(".")[0].strip() in PRESET_SECTIONS]
        cfg = self.replace(preset_overrides=(*self.preset_overrides, *edits)) if edits else self
        for a in (a for a in assignments if a not in edits):
            key, _, text = a.partition("=")
            if key.strip() in MOVED:  # an old job file's second copy: the same value is no change, another refused
                moved(cfg, key.strip(), text)
            else:
                cfg = apply_overrides(cfg, [a])
        return cfg

    def base_preset(self) -> Preset:
        """The policy preset ``policy_preset`` with ``preset_overrides`` applied."""
        from .overrides import apply_overrides

        return apply_overrides(policy_preset(self.policy_preset), list(self.preset_overrides))

    def start_preset(self) -> Preset:
        """The policy preset a start made here is built with: ``policy_preset``, its actor and SFT steps
        replaced by ``start_actor`` and ``start_sft_steps`` where set (a baseline's own policy)."""
        p = self.base_preset()
        if self.start_actor is not None and not self.start_actor.wraps_flow_base:  # expo: SFT trains its base
            p = dataclasses.replace(p, policy=dataclasses.replace(p.policy, actor=self.start_actor))
        if self.start_sft_steps is not None:
            p = dataclasses.replace(p, sft=dataclasses.replace(p.sft, steps=self.start_sft_steps))
        return p

    def flat(self) -> dict[str, str]:
        """Every field as a flat ``a.b.c -> str`` dict (MLflow params)."""
        out = {}

        def walk(prefix, value):
            if dataclasses.is_dataclass(value):
                for f in dataclasses.fields(value):
                    walk(f"{prefix}{f.name}.", getattr(value, f.name))
            else:
                out[prefix[:-1]] = str(value)

        walk("", self)
        return out


TRAIN_PRESETS: dict[str, TrainConfig] = {
    # Seconds to a minute: state-only policy, tiny critic, short warm-up, few groups.
    "debug": TrainConfig(
        policy_preset="debug-state",
        budget=Budget(online_minutes=3.0, groups=12),
        learner=LearnerConfig(critic=CriticConfig(hidden=64, chunk_hidden=32), batch_size=32, critic_warmup=40,
                              losses=LossConfig()),
        shard_rows=256, checkpoint_every=4, eval_trials=3, sft_demos=2, log_every_s=3.0,
        periodic_eval=PeriodicEval(every_robot_minutes=0.1, trials=2)),
    # Minutes: the privileged state instead of the cameras (no rendering, no encoder to pretrain),
    # a real-sized actor and the debug critic; what the learning check and the simulated comparisons run.
    "state": TrainConfig(
        policy_preset="state",
        budget=Budget(online_minutes=None, robot_minutes=30.0),  # paced (SPEC §8): robot time is the budget
        learner=LearnerConfig(critic=CriticConfig(hidden=64, chunk_hidden=32), batch_size=64, critic_warmup=200,
                              actor_lr=1e-4),  # 3e-4: same mean, far wider spread between runs (notebook §4)
        shard_rows=2048, eval_trials=50, sft_demos=10, periodic_eval=PeriodicEval(every_robot_minutes=3.0)),
    "default": TrainConfig(),
}
# The state preset's learner on the goal-relative state features (policy preset "state-rel", notebook §16).
TRAIN_PRESETS["state-rel"] = dataclasses.replace(TRAIN_PRESETS["state"], policy_preset="state-rel")
TRAIN_PRESETS["state-rel-wide"] = dataclasses.replace(TRAIN_PRESETS["state"], policy_preset="state-rel-wide")
# The state preset's learner on the cameras (policy preset "default": the shipped frozen encoder): the comparison
# of vision against privileged state changes the features and nothing else (issue 13, notebook §20).
TRAIN_PRESETS["vision"] = dataclasses.replace(TRAIN_PRESETS["state"], policy_preset="default")


def train_preset(name: str) -> TrainConfig:
    return pick(TRAIN_PRESETS, name, "preset")
