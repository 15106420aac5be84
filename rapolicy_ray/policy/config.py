"""Policy configuration: frozen dataclasses with one line of doc per field, and named presets."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..core.choices import pick, unknown


@dataclass(frozen=True)
class EncoderConfig:
    """The frozen encoder ("the VLM"): cameras + instruction -> one feature vector."""

    #: "vision": two CNNs + pooled MiniLM tokens; "state": the privileged state itself (tests, debugging).
    kind: str = "vision"
    #: Side of the camera images the CNNs read (px).
    image_size: int = 96
    #: CNN channel widths, one 3x3 conv per entry.
    channels: tuple[int, ...] = (32, 32, 32, 32)
    #: Stride of each conv (one per channel entry): the last map's side is image_size / prod(strides), and the
    #: spatial soft-argmax reads positions off it (24 x 24 at 96 px: sub-millimetre keypoints near the socket,
    #: where a 6 x 6 map gave centimetres; notebook §1). None: all 2 (encoders saved before strides).
    strides: tuple[int, ...] | None = (2, 2, 1, 1)
    #: Output features per camera.
    camera_dim: int = 128
    #: Append the soft-argmax (x, y; -1..1) of each camera's first this-many channels to the features: the
    #: keypoint head's channels (one per keypoint body of the tasks, PretrainConfig.keypoint_weight) read directly
    #: (notebook §1.2 (k)). 0: none (the encoders saved before the field).
    keypoint_features: int = 9
    #: Output features of the attention-pooled instruction.
    language_dim: int = 64
    #: Separate CNN per camera (True) or one shared CNN with a camera embedding (False).
    separate_cameras: bool = True
    #: "state" only: append the task's goal-relative geometry and tanh(position / this, m); None: the state alone.
    relative_scale: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("vision", "state"):
            raise ValueError(f"EncoderConfig.kind must be 'vision' or 'state', got {self.kind!r}")
        if self.relative_scale is not None and (self.kind != "state" or not self.relative_scale > 0):
            raise ValueError(f"EncoderConfig.relative_scale {self.relative_scale} needs kind 'state' and a scale "
                             "above 0 (metres, e.g. 0.005); the vision encoder learns its own geometry")
        if not 0 <= self.keypoint_features <= self.channels[-1]:
            raise ValueError(f"EncoderConfig.keypoint_features {self.keypoint_features} must be between 0 and the "
                             f"last conv's channels ({self.channels[-1]}); e.g. keypoint_features=0 for none")
        if self.strides is not None and len(self.strides) != len(self.channels):
            raise ValueError(f"EncoderConfig.strides {self.strides} needs one stride per channel entry "
                             f"{self.channels}; e.g. strides={(2,) * len(self.channels)}")

    @property
    def conv_strides(self) -> tuple[int, ...]:
        """The stride of each conv (``strides``, or all 2 for an encoder saved before the field existed)."""
        return tuple(self.strides) if self.strides is not None else (2,) * len(self.channels)


#: Valid ``CriticConfig.aggregate`` values.
AGGREGATES = ("min", "mean-minus-std")


@dataclass(frozen=True)
class CriticConfig:
    """Sizes of the critic."""

    #: Width of the state backbone and the heads.
    hidden: int = 256
    #: Hidden size of the GRU over the action chunk.
    chunk_hidden: int = 128
    #: Q heads (2: the method's twin critics).
    ensemble: int = 2
    #: How the heads' estimates become one lower estimate: "min" (the method) or "mean-minus-std" (ALOE).
    aggregate: str = "min"
    #: k of "mean-minus-std": mean_i Q_i - k std_i Q_i (population std; with two heads and k = 1, the minimum).
    aggregate_k: float = 1.0
    #: LayerNorm after every hidden layer of backbone and heads (RLPD's and HIL-SERL's critics) instead of after
    #: the first only (the method's).
    layer_norm_every: bool = False

    def __post_init__(self) -> None:
        if self.ensemble < 2:
            raise ValueError(f"CriticConfig.ensemble must be >= 2 (a lower estimate needs two heads), got {self.ensemble}")
        if self.aggregate not in AGGREGATES:
            raise unknown("critic aggregate", self.aggregate, AGGREGATES)


#: Valid ``ActorConfig.kind`` values: the method's flow actor, HIL-SERL's Gaussian, EXPO-FT's edited flow.
ACTOR_KINDS = ("flow", "gaussian", "expo")


@dataclass(frozen=True)
class ActorConfig:
    """The action expert: the flow-matching F_theta(s, z), or a baseline's Gaussian head."""

    #: Hidden width of the velocity MLP.
    hidden: int = 512
    #: Residual MLP blocks.
    blocks: int = 3
    #: Sinusoidal embedding size of the flow time tau.
    time_dim: int = 32
    #: Euler steps used by rollout and learning (1: the paper's one-step actor; 2, 3: ablations).
    flow_steps: int = 1
    #: Least std (raw units) of an input's standardisation: a feature nearly constant in the demos stays finite.
    input_std_floor: float = 0.01
    #: Standardised inputs are clipped to +-this: online states beyond the demos' range stay in range.
    input_clip: float = 5.0
    #: "flow": the one-step flow actor F(s, z) (the method); "gaussian": a tanh-Gaussian (HIL-SERL's SAC policy).
    kind: str = "flow"
    #: Steps per chunk (None: the task's H; 1: single actions at the control rate, as HIL-SERL acts).
    chunk_len: int | None = None
    #: Initial SAC temperature alpha of a "gaussian" actor, or of an "expo" actor's edit policy (HIL-SERL: 0.01).
    init_temperature: float = 0.01
    #: "expo": base chunks sampled per decision; each is also edited, and the highest-Q of the 2N is executed.
    candidates: int = 8
    #: "expo": bound of the edit, a + edit_scale * u with u in (-1, 1) (EXPO-FT: 0.2).
    edit_scale: float = 0.2

    def __post_init__(self) -> None:
        if self.kind not in ACTOR_KINDS:
            raise unknown("actor kind", self.kind, ACTOR_KINDS)
        if self.chunk_len is not None and self.chunk_len < 1:
            raise ValueError(f"ActorConfig.chunk_len must be >= 1 or None (the task's H), got {self.chunk_len}")
        if not self.init_temperature > 0:
            raise ValueError(f"ActorConfig.init_temperature must be > 0, got {self.init_temperature}")
        if self.candidates < 1 or not self.edit_scale > 0:
            raise ValueError(f"ActorConfig.candidates must be >= 1 and edit_scale > 0, got {self.candidates} and "
                             f"{self.edit_scale}")

    @property
    def wraps_flow_base(self) -> bool:
        """True for an actor made around an SFT flow actor (EXPO-FT): the SFT trains the base, as for the method."""
        return self.kind == "expo"


@dataclass(frozen=True)
class SFTConfig:
    """Supervised fine-tuning of the actor on demonstrations (flow-matching loss)."""

    #: Gradient steps.
    steps: int = 2000
    #: Chunks per batch.
    batch_size: int = 128
    #: Adam learning rate.
    lr: float = 3e-4
    #: Weight decay (AdamW).
    weight_decay: float = 1e-4
    #: Seed of batch sampling, the flow noise and the initialisation.
    seed: int = 0
    #: A chunk at every this many demo steps (1: every step; H: one per executed chunk, as the online replay keeps
    #: its rows; issue 43 measures what the difference costs an actor).
    chunk_stride: int = 1

    def __post_init__(self) -> None:
        if self.chunk_stride < 1:
            raise ValueError(f"SFTConfig.chunk_stride must be a positive number of steps, got {self.chunk_stride}")


@dataclass(frozen=True)
class PretrainConfig:
    """Pretraining of the vision encoder on a broad corpus of frames from all five scenes."""

    #: Episodes per task (prompt cycled for five-task) in the corpus: many object layouts, sparsely sampled
    #: (notebook §1.2: 540 episodes at every sixth frame against 180 at every second, 4.9 against 7.7 mm).
    episodes_per_task: int = 540
    #: Expert noise values the corpus is gathered with (each episode picks one).
    noises: tuple[float, ...] = (0.0, 0.3, 0.6)
    #: Keep every k-th frame (neighbouring frames are near duplicates).
    frame_stride: int = 6
    #: Within this xy distance of its goal (an object against its socket, basket, block or board; m), keep every
    #: ``near_goal_stride``-th frame instead: where millimetres decide, and what a uniform stride samples least.
    #: 0: off.
    near_goal_m: float = 0.0
    #: The stride of the frames within ``near_goal_m`` of the goal.
    near_goal_stride: int = 1
    #: Gradient steps (at most: the held-out stopping rule keeps the best checkpoint seen; 4,000 under-fit their
    #: own frames, notebook §1.2 (i)).
    steps: int = 12000
    #: Frames per batch.
    batch_size: int = 64
    #: Adam learning rate (cosine-decayed to zero over ``steps``).
    lr: float = 1e-3
    #: First reset seed of the corpus (kept apart from demo and eval seeds).
    seed: int = 100_000
    #: Episodes per task of the held-out validation frames (seeds apart from the corpus'); 0: no stopping rule.
    val_episodes: int = 6
    #: Validate (and keep the best weights) every this many steps.
    val_every: int = 250
    #: Colour jitter: each training image's brightness and contrast scaled by 1 +- this (uniform).
    jitter: float = 0.1
    #: Also regress each task's goal-relative positions in the hand's frame (what the wrist camera sees linearly;
    #: notebook §1.2 (h)); False: the world-frame state alone (the encoders of sessions 1-17).
    hand_frame: bool = False
    #: Share of episodes whose expert aims its placement off (``PickPlaceExpert.misaim``) through its first
    #: ``misaim_steps`` steps of lowering: the jams at the goal a learning policy makes (a prong pressed on the rim,
    #: the charger tilted in the grip), which a clean expert never shows (notebook §23). 0: none.
    misaim_share: float = 0.0
    #: The aim's xy error (m): uniform in this range, in a uniform direction.
    misaim_xy: tuple[float, float] = (0.003, 0.010)
    #: The aim's heading error (rad): uniform in +- this.
    misaim_yaw: float = 0.2
    #: Steps of lowering the aim stays off before the expert aims at the placement again.
    misaim_steps: int = 15
    #: Weight (per squared pixel) of a keypoint head: one soft-argmax channel per body of each task's
    #: ``keypoint_bodies`` placed where the cameras see it (notebook §1.2 (k)); 0: none.
    keypoint_weight: float = 0.01

    def __post_init__(self) -> None:
        if not 0 <= self.misaim_share <= 1 or not 0 <= self.misaim_xy[0] <= self.misaim_xy[1]:
            raise ValueError(f"PretrainConfig.misaim_share must be in [0, 1] (got {self.misaim_share}) and misaim_xy "
                             f"a range (low, high) of metres with 0 <= low <= high (got {self.misaim_xy})")


@dataclass(frozen=True)
class PolicyConfig:
    """Everything that shapes the policy network; saved with every checkpoint."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    actor: ActorConfig = field(default_factory=ActorConfig)
    #: The critic an "expo" actor selects its chunks with (the learner's, copied in after each update); else None.
    selector: CriticConfig | None = None
    #: Vision only: append a frozen ridge read-out of the task's state from [features, proprio] and its
    #: goal-relative geometry at this scale (m; ``policy/readout.py``, the notebook section 21); None: none.
    state_readout: float | None = None
    #: Expert episodes the state read-out is fitted on (``workflows/readout.py``).
    readout_episodes: int = 30
    #: The read-out also reads the squares and products of the task's keypoint channels and the proprio.
    readout_keypoint_terms: bool = False
    #: The read-out's ridge, per frame on standardised inputs (``readout.ridge_fit``; notebook §22.1).
    readout_ridge: float = 1e-2
    #: Further expert episodes the read-out is fitted on, whose expert misaims its placement
    #: (``PretrainConfig.misaim_share``): the jams a learning policy makes at the goal (notebook §23). 0: none.
    readout_misaim_episodes: int = 0
    #: The actor and critic read the read-out's state features alone, not the encoder's beside them (as a
    #: spatial-autoencoder policy reads its feature points; the notebook section 22).
    readout_only: bool = False

    def __post_init__(self) -> None:
        if self.state_readout is not None and (self.encoder.kind != "vision" or not self.state_readout > 0):
            raise ValueError(f"PolicyConfig.state_readout {self.state_readout} needs the vision encoder and a scale "
                             "above 0 (metres, e.g. 0.005); the state encoder reads the state itself")
        if self.readout_misaim_episodes < 0:
            raise ValueError(f"PolicyConfig.readout_misaim_episodes must be >= 0 (0: none), got "
                             f"{self.readout_misaim_episodes}")
        if not self.readout_ridge > 0:
            raise ValueError(f"PolicyConfig.readout_ridge must be above 0 (e.g. 1e-4), got {self.readout_ridge}")
        if self.readout_only and self.state_readout is None:
            raise ValueError("PolicyConfig.readout_only needs a state read-out: set state_readout (e.g. 0.005) too")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PolicyConfig":
        selector = d.get("selector")
        return cls(encoder=encoder_config(d.get("encoder", {})), actor=_build(ActorConfig, d.get("actor", {})),
                   selector=None if selector is None else _build(CriticConfig, selector),
                   **{k: d[k] for k in ("state_readout", "readout_episodes", "readout_keypoint_terms",
                                                  "readout_ridge", "readout_misaim_episodes", "readout_only")
                                                  if k in d})


def encoder_config(values: dict) -> EncoderConfig:
    """An EncoderConfig from its saved dict; one saved before ``strides`` existed is the all-stride-2 CNN it was,
    one saved before ``keypoint_features`` existed has none."""
    enc = dict(values)
    # A learnt soft-argmax temperature (notebook §1.2 (g)) is gone: every encoder saved with it off loads.
    if enc.pop("learn_temperature", False):
        raise ValueError("this encoder learnt its soft-argmax temperatures, an experiment removed in session 27 "
                         "(notebook §1.2 (g)); use the shipped encoder or pretrain one anew (rapolicy pretrain-encoder)")
    if enc and "keypoint_features" not in enc:
        enc["keypoint_features"] = 0
    for key in ("channels", "strides"):
        if enc.get(key) is not None:
            enc[key] = tuple(enc[key])
    if "channels" in enc and "strides" not in enc:
        enc["strides"] = None
    return _build(EncoderConfig, enc)

def _build(cls, values: dict):
    """Construct ``cls`` from a dict, rejecting unknown keys with the closest valid name."""
    names = sorted(f.name for f in dataclasses.fields(cls))
    for key in values:
        if key not in names:
            raise unknown(f"{cls.__name__} key", key, names)
    return cls(**values)


@dataclass(frozen=True)
class Preset:
    """A named bundle of policy, SFT and pretraining settings."""

    policy: PolicyConfig
    sft: SFTConfig
    pretrain: PretrainConfig


# The privileged state as features with a 256 x 2 actor: what the policy learns when perception is perfect (the
# upper bound the vision encoder is measured against); `state-rel-wide` below has the `default` preset's 512 x 3.
_STATE = Preset(
    PolicyConfig(EncoderConfig(kind="state"), ActorConfig(hidden=256, blocks=2, time_dim=16)),
    SFTConfig(steps=1500, batch_size=128, lr=1e-3),
    PretrainConfig(episodes_per_task=0),
)

PRESETS: dict[str, Preset] = {
    # Seconds: tiny images and networks; drives the end-to-end tests.
    "debug": Preset(
        PolicyConfig(EncoderConfig(image_size=32, channels=(8, 16), strides=(2, 1), camera_dim=16, language_dim=8),
                     ActorConfig(hidden=64, blocks=1, time_dim=8)),
        SFTConfig(steps=150, batch_size=64, lr=1e-3),
        PretrainConfig(episodes_per_task=2, noises=(0.0, 0.5), frame_stride=4, steps=60, batch_size=32,
                       val_episodes=1, val_every=20),
    ),
    # The same tiny actor on the privileged state: no rendering, no encoder to pretrain.
    "debug-state": Preset(
        PolicyConfig(EncoderConfig(kind="state"), ActorConfig(hidden=64, blocks=1, time_dim=8)),
        SFTConfig(steps=150, batch_size=64, lr=1e-3),
        PretrainConfig(episodes_per_task=0),
    ),
    "state": _STATE,
    # The state preset with the goal-relative geometry a wrist camera gives (policy/state_features.py), at 5 mm.
    "state-rel": dataclasses.replace(_STATE, policy=dataclasses.replace(
        _STATE.policy, encoder=EncoderConfig(kind="state", relative_scale=0.005))),
    # state-rel with the `default` preset's actor width and depth (512 x 3): from the expert's 100 pick-banana demos
    # the 256 x 2 actor learns 30 of 50 and this one 46 (three SFT seeds each; notebook issue-43-session-34).
    "state-rel-wide": dataclasses.replace(_STATE, policy=dataclasses.replace(
        _STATE.policy, encoder=EncoderConfig(kind="state", relative_scale=0.005),
        actor=ActorConfig(hidden=512, blocks=3, time_dim=16))),
    # The shipped encoder, its features ending with the frozen state read-out (keypoint terms): the 10-demo
    # plug-charger SFT from 1.7% to 15% on 20 trials, the socket's heading kept (notebook §21); fitted on 600 expert
    # episodes at ridge 1e-4 it reads charger to socket to 1.8 mm held out (2.9 at 150 and 1e-2; notebook §22.1).
    # The fitted read-outs ship beside the encoder (rapolicy pretrain-encoder --readouts-only).
    "default": Preset(PolicyConfig(state_readout=0.005, readout_episodes=600, readout_keypoint_terms=True,
                                   readout_ridge=1e-4),
                      SFTConfig(), PretrainConfig()),
}


def preset(name: str) -> Preset:
    return pick(PRESETS, name, "preset")
