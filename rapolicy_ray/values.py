"""The learned V(s_t) along rollouts, with and without an operator's disturbance (the paper's value figure).

``rapolicy values --checkpoint RUN_DIR --task TASK [--disturb]``: the newest
``learner.pt`` under the run (or the file given) gives the critic, whose sizes
are read off the checkpoint's tensor shapes; the policy directory gives the
frozen encoder (and, with ``--policy-actor``, the actor). By default the actor
acting in the rollouts is the checkpoint's own, so the values plotted are of
the policy this critic was being trained alongside. The value is the ONLINE
critic's V(s_t) (``Critic.v``), not the EMA target V'.

Rollouts are evaluate.py's: z ~ N(0, I) from the reset seed, no exploration
noise, one decision per action chunk. A ``Disturbance`` knocks the task's
object away at one decision (opening the fingers first when it is held), as the
paper's person moves the lemon just before the grasp; the same seeds run with
and without it, so the two panels differ only by the disturbance.
"""

from __future__ import annotations

import csv
import json
import math
import pickle
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from .envs import PROPRIO_DIM, EnvConfig, ManipulationEnv, make_env, resolve_task
from .envs.chunking import execute_chunk
from .envs.env import WORKSPACE
from .envs.scene import FINGER_RANGE
from .envs.sim import Sim
from .learner.critic import Critic, CriticConfig
from .learner.train_loop import CHECKPOINT_FILE
from .policy.evaluate import EVAL_SEED
from .policy.policy import Policy, check_and_load

#: A knocked object stays this far inside the hand's reach (m), so the policy can still get it.
REACH_MARGIN = 0.03
#: Gap left between a placed object and the table top (m): no initial interpenetration.
TABLE_CLEARANCE = 0.0005


@dataclass(frozen=True)
class Disturbance:
    """An operator knocking the task's object away once, as in the paper's disturbed rollout."""

    #: Decision (action chunk index, from 0) before which the object is moved.
    at: int = 1
    #: Displacement of the object on the table (dx, dy), metres.
    shift: tuple[float, float] = (0.06, 0.08)
    #: Open the fingers if the object is held (pulled out of the hand); False leaves the hand as it is.
    release: bool = True

    def __post_init__(self) -> None:
        if self.at < 0:
            raise ValueError(f"Disturbance.at must be a decision index >= 0, got {self.at}")
        if len(self.shift) != 2 or not all(math.isfinite(s) for s in self.shift) or not any(self.shift):
            raise ValueError(f"Disturbance.shift must be two finite metres (dx, dy), not both 0, got {self.shift}")


@dataclass(frozen=True)
class DisturbanceEvent:
    """What one disturbance did."""

    #: Decision index it came before.
    decision: int
    #: The body moved.
    object: str
    #: Its xy just before (m).
    xy_before: tuple[float, float]
    #: Its xy just after (m).
    xy_after: tuple[float, float]
    #: The object was held and the fingers were opened.
    released: bool


def main_object(task) -> str:
    """The object the instruction is about: five-task's commanded one, else the task's first."""
    goal = getattr(task, "goal", None)
    return goal[1] if goal is not None else task.objects[0]


def _shifted_xy(xy: np.ndarray, shift) -> np.ndarray:
    """xy + shift; a component that would leave the hand's reach is mirrored (same distance, other way)."""
    out = xy.astype(float).copy()
    for k in range(2):
        lo, hi = WORKSPACE[k, 0] + REACH_MARGIN, WORKSPACE[k, 1] - REACH_MARGIN
        v = xy[k] + shift[k]
        out[k] = v if lo <= v <= hi else xy[k] - shift[k]
    return np.clip(out, WORKSPACE[:2, 0] + REACH_MARGIN, WORKSPACE[:2, 1] - REACH_MARGIN)


def _rest_z(sim: Sim, body: str) -> float:
    """The body's z that puts its lowest point (geom bounding boxes, current pose) on the table top (z = 0)."""
    m, d = sim.model, sim.data
    lowest = math.inf
    for g in sim.body_geoms(body):
        centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        rot = d.geom_xmat[g].reshape(3, 3)
        lowest = min(lowest, d.geom_xpos[g, 2] + rot[2] @ centre - np.abs(rot[2]) @ half)
    return float(sim.pos(body)[2] - lowest + TABLE_CLEARANCE)


def _open_fingers(sim: Sim) -> None:
    """Fingers fully open at once (a person pulling the object out of the hand); the next action commands them."""
    for q, v in zip(sim.finger_qadr, sim.finger_dadr):
        sim.data.qpos[q] = FINGER_RANGE
        sim.data.qvel[v] = 0.0
    sim.set_gripper_target(2 * FINGER_RANGE)


def disturb(env: ManipulationEnv, d: Disturbance, decision: int) -> DisturbanceEvent:
    """Knock the task's object ``d.shift`` away on the table, upright at its current yaw; returns what moved.

    Works on any ``ManipulationEnv`` between decisions (a simulated operator could call it too).
    """
    sim = env.sim
    obj = main_object(env.task)
    before = sim.pos(obj)
    held = d.release and sim.grasped(obj)
    if held:
        _open_fingers(sim)
    xy = _shifted_xy(before[:2], d.shift)
    yaw = sim.yaw(obj)
    # Upright first, then lowered onto the table: a charger knocked from the hand lands, it is not left hanging.
    sim.set_free_pose(obj, [*xy, before[2]], yaw=yaw)
    sim.forward()
    sim.set_free_pose(obj, [*xy, _rest_z(sim, obj)], yaw=yaw)
    sim.forward()
    after = sim.pos(obj)
    return DisturbanceEvent(decision, obj, (float(before[0]), float(before[1])), (float(after[0]), float(after[1])),
                            bool(held))


# -- checkpoint and policy ----------------------------------------------------------------------------------------
def _run_dir_of(pt: Path) -> Path | None:
    """``<run>`` of ``<run>/ray_results/.../learner.pt`` (launch.py's RunConfig storage path), else None."""
    return next((a.parent for a in pt.parents if a.name == "ray_results"), None)


def find_checkpoint(path) -> tuple[Path, Path | None]:
    """(learner.pt, run dir or None): the file given, or the newest one under ``<run dir>/ray_results``."""
    p = Path(path)
    if p.is_file():
        return p, _run_dir_of(p)
    if not p.is_dir():
        raise FileNotFoundError(f"--checkpoint {p} does not exist; pass a run directory or a {CHECKPOINT_FILE} file")
    root = p / "ray_results" if (p / "ray_results").is_dir() else p
    found = sorted(root.glob(f"**/{CHECKPOINT_FILE}"), key=lambda f: (f.stat().st_mtime, str(f)))
    if not found:
        raise FileNotFoundError(f"no {CHECKPOINT_FILE} under {p} (the learner writes one to "
                                f"{p}/ray_results/learner/checkpoint_*/ every checkpoint_every groups); "
                                "pass a run whose learner has checkpointed, or the file itself")
    return found[-1], _run_dir_of(found[-1]) or p


def load_state(pt: Path) -> dict:
    try:
        state = torch.load(pt, weights_only=True, map_location="cpu")
    except (RuntimeError, EOFError, KeyError, ValueError, pickle.UnpicklingError) as e:  # what torch raises on junk
        why = (str(e).splitlines() or [""])[0][:200]
        raise ValueError(f"{pt} cannot be read ({type(e).__name__}: {why}); if the run is still writing it, "
                         f"run again, or pass an older {CHECKPOINT_FILE}") from None
    if not isinstance(state, dict) or "critic" not in state:
        raise ValueError(f"{pt} is not a learner checkpoint (no 'critic' entry); pass a {CHECKPOINT_FILE} "
                         "written by the learner")
    return state


def critic_config(critic_state: dict) -> CriticConfig:
    """The sizes a critic state dict was built with, read off its tensor shapes."""
    return CriticConfig(hidden=int(critic_state["backbone.0.weight"].shape[0]),
                        chunk_hidden=int(critic_state["chunk.weight_hh_l0"].shape[1]))


def load_critic(state: dict, pt: Path, policy: Policy, policy_dir: Path) -> Critic:
    """The online critic of the checkpoint, sized from its tensors, checked against the policy's dimensions."""
    sd = state["critic"]
    inputs, actions = int(sd["backbone.0.weight"].shape[1]), int(sd["chunk.weight_ih_l0"].shape[1])
    want = policy.feature_dim + PROPRIO_DIM
    if (inputs, actions) != (want, policy.action_dim):
        raise ValueError(f"{pt}: its critic takes {inputs} state inputs and {actions}-d actions, but policy "
                         f"{policy_dir} gives {policy.feature_dim} + {PROPRIO_DIM} and {policy.action_dim}-d; "
                         "pass --policy with the policy this run trained from")
    critic = Critic(policy.feature_dim, PROPRIO_DIM, policy.action_dim, critic_config(sd))
    check_and_load(critic, sd, pt)
    critic.input_clip = policy.actor.config.input_clip  # the clip is config, not a tensor of the checkpoint
    return critic.eval()


def _mlflow_sft_checkpoint(run_dir: Path, run_id: str | None) -> Path | None:
    """The ``sft_checkpoint`` param job.py logs, from the run's default sqlite store (None when not there)."""
    db = run_dir.parent / "mlflow.db"
    if not run_id or not db.exists():
        return None
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    from .tracking import sqlite_uri

    try:
        value = MlflowClient(sqlite_uri(run_dir.parent)).get_run(run_id).data.params.get("sft_checkpoint")
    except MlflowException:
        return None
    return Path(value) if value else None


def find_policy(run_dir: Path | None, state: dict) -> Path:
    """The run's policy: final_policy, summary.json's final policy, sft/policy, then MLflow's sft_checkpoint."""
    if run_dir is None:
        raise ValueError("the checkpoint is not inside a run directory (<run>/ray_results/...); pass --policy")
    candidates = [run_dir / "final_policy"]
    summary = run_dir / "summary.json"
    if summary.exists():
        final = json.loads(summary.read_text()).get("final_policy")
        candidates += [Path(final)] if final else []
    candidates.append(run_dir / "sft" / "policy")
    for c in candidates:
        if (c / "config.json").exists():
            return c
    sft = _mlflow_sft_checkpoint(run_dir, state.get("mlflow_run_id"))
    if sft is not None and (sft / "config.json").exists():
        return sft
    raise FileNotFoundError(f"no policy found for run {run_dir} (no final_policy, sft/policy or recorded "
                            "sft_checkpoint); pass --policy POLICY_DIR")


@dataclass
class Loaded:
    """A critic and the policy it is evaluated along."""

    policy: Policy
    critic: Critic
    checkpoint: Path
    policy_dir: Path
    run_dir: Path | None
    #: The checkpoint's learner counters (critic_steps, actor_steps, groups).
    counters: dict = field(default_factory=dict)


def load(checkpoint, task: str, policy_dir=None, policy_actor: bool = False) -> Loaded:
    """Critic from ``checkpoint`` (run dir or learner.pt); policy from ``policy_dir`` or the run's own.

    The actor is the checkpoint's unless ``policy_actor``: the policy directory then supplies it too.
    """
    pt, run_dir = find_checkpoint(checkpoint)
    state = load_state(pt)
    pdir = Path(policy_dir) if policy_dir is not None else find_policy(run_dir, state)
    policy = Policy.load(pdir, task=task)
    critic = load_critic(state, pt, policy, pdir)
    if not policy_actor:
        try:
            check_and_load(policy.actor, state["actor"], pt)
        except ValueError:
            raise ValueError(f"{pt}: its actor does not fit policy {pdir}'s; pass --policy with the policy this "
                             "run trained from (or --policy-actor to act with the policy's own)") from None
    return Loaded(policy, critic, pt, pdir, run_dir, dict(state.get("counters", {})))


# -- rollouts ------------------------------------------------------------------------------------------------------
@dataclass
class ValueRollout:
    """One rollout's values: one entry per decision (action chunk)."""

    #: Reset seed (also seeds the latents z).
    seed: int
    #: Prompt index and text.
    prompt: int
    instruction: str
    #: V(s_t) of the online critic at each decision, (T,).
    values: np.ndarray
    #: Control step at each decision, (T,).
    steps: np.ndarray
    #: The frozen encoder's features and the proprio V was computed on, (T, F) and (T, P).
    features: np.ndarray
    proprio: np.ndarray
    success: bool
    #: Why it failed ("" on success or a time-out).
    failure_reason: str
    #: The disturbance asked for (None: an undisturbed rollout).
    disturbance: Disturbance | None = None
    #: What the disturbance did (empty when undisturbed, or the episode ended before it).
    events: list[DisturbanceEvent] = field(default_factory=list)

    @property
    def decisions(self) -> int:
        return len(self.values)

    def record(self) -> dict:
        """The series as JSON-able values (features left out: they are the encoder's, not the figure's)."""
        return {"mode": "disturbed" if self.disturbance is not None else "undisturbed", "seed": self.seed,
                "prompt": self.prompt, "instruction": self.instruction, "success": self.success,
                "failure_reason": self.failure_reason, "decisions": self.decisions,
                "steps": self.steps.tolist(), "values": self.values.tolist(),
                "disturbance": asdict(self.disturbance) if self.disturbance is not None else None,
                "events": [asdict(e) for e in self.events]}


def rollout_values(policy: Policy, critic: Critic, env: ManipulationEnv, seed: int,
                   disturbance: Disturbance | None = None, steps: int | None = None) -> ValueRollout:
    """One episode without exploration noise, V(s_t) before every decision (after a disturbance at it)."""
    rng = np.random.default_rng(seed)  # evaluate.py's latent stream: undisturbed rollouts are its trials
    obs, info = env.reset(seed=seed)
    values, stamps, feats, props, events = [], [], [], [], []
    step = 0
    while True:
        if disturbance is not None and len(values) == disturbance.at:
            events.append(disturb(env, disturbance, len(values)))
            obs = env.observe()  # V(s_t) and the action see the knocked-away object
        f, p = policy.encode([obs]), obs["proprio"][None]
        with torch.no_grad():
            values.append(float(critic.v(torch.as_tensor(f, dtype=torch.float32), torch.as_tensor(p)).item()))
        stamps.append(step)
        feats.append(f[0])
        props.append(p[0])
        z = rng.standard_normal((policy.chunk_len, policy.action_dim)).astype(np.float32)
        r = execute_chunk(env, np.clip(policy.sample(f, p, z[None], steps)[0], -1, 1))
        obs, info, step = r.obs, r.info, r.info["step"]
        if r.terminated or r.truncated:
            break
    return ValueRollout(seed, int(info["prompt"]), env.task.instruction, np.array(values), np.array(stamps),
                        np.stack(feats), np.stack(props), bool(info["success"]), info.get("failure_reason", ""),
                        disturbance, events)


def value_rollouts(loaded: Loaded, task: str, n: int, seed: int = EVAL_SEED, disturbance: Disturbance | None = None,
                   max_steps: int | None = None, steps: int | None = None, progress=None) -> list[ValueRollout]:
    """``n`` rollouts on reset seeds ``seed``, ``seed + 1``, ...; ``max_steps`` shortens the task's time limit."""
    if n <= 0:
        raise ValueError(f"--rollouts must be positive, got {n}")
    policy = loaded.policy
    state = policy.config.encoder.kind == "state"
    env = make_env(task, EnvConfig(render=not state, image_size=policy.config.encoder.image_size,
                                   max_steps=max_steps))
    try:
        if env.task.chunk_len != policy.chunk_len:
            raise ValueError(f"policy {loaded.policy_dir} makes chunks of {policy.chunk_len} steps, task {task!r} "
                             f"uses H = {env.task.chunk_len}; pass --policy trained on {task!r}")
        out = []
        for i in range(n):
            out.append(rollout_values(policy, loaded.critic, env, seed + i, disturbance, steps))
            if progress is not None:
                progress(out[-1])
        return out
    finally:
        env.close()


# -- figure and series ---------------------------------------------------------------------------------------------
def _outcome(r: ValueRollout) -> str:
    if r.success:
        return "success"
    return f"failure ({r.failure_reason})" if r.failure_reason else "failure (time limit)"


def _summary(r: ValueRollout) -> str:
    return (f"  seed {r.seed}{' disturbed' if r.disturbance else ''}: {_outcome(r)}, {r.decisions} decisions, "
            f"V {r.values[0]:.2f} -> {r.values[-1]:.2f}")


def plot_values(undisturbed: list[ValueRollout], disturbed: list[ValueRollout], path, title: str) -> Path:
    """Undisturbed rollouts left, disturbed right (one panel when none): V(s_t) per decision, one line each.

    A grey dashed line marks each disturbance; the legend says success or failure.
    """
    from .plots import pyplot

    plt = pyplot()
    from matplotlib.ticker import MaxNLocator

    panels = [("undisturbed", undisturbed)] + ([("disturbed", disturbed)] if disturbed else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.8), sharey=True, squeeze=False)
    for ax, (name, rollouts) in zip(axes[0], panels):
        marked = False
        for i, r in enumerate(rollouts):
            color = f"C{i % 10}"  # the same seed keeps its colour in both panels
            ax.plot(np.arange(r.decisions), r.values, color=color, marker=".", label=f"seed {r.seed}: {_outcome(r)}")
            for e in r.events:
                # One neutral style: the rollouts' disturbances usually share a decision and would hide each other.
                ax.axvline(e.decision, color="0.3", linestyle="--", linewidth=1.2,
                           label=None if marked else "object knocked away")
                marked = True
        if name == "disturbed":
            d = rollouts[0].disturbance
            name = f"disturbed: {main_object_name(rollouts)} moved {math.hypot(*d.shift):.2f} m at decision {d.at}"
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("decision (action chunk)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    axes[0][0].set_ylabel("V(s_t), online critic")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def main_object_name(rollouts: list[ValueRollout]) -> str:
    names = sorted({e.object for r in rollouts for e in r.events})
    return ", ".join(names) or "object (never reached)"


def write_series(rollouts: list[ValueRollout], out: Path, meta: dict) -> tuple[Path, Path]:
    """values.json (meta + one record per rollout) and values.csv (one row per decision)."""
    js = out / "values.json"
    js.write_text(json.dumps({**meta, "rollouts": [r.record() for r in rollouts]}, indent=1))
    cs = out / "values.csv"
    with cs.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["mode", "seed", "decision", "step", "value", "disturbed_here", "success"])
        for r in rollouts:
            mode = r.record()["mode"]
            marks = {e.decision for e in r.events}
            for t in range(r.decisions):
                w.writerow([mode, r.seed, t, int(r.steps[t]), f"{r.values[t]:.6g}", int(t in marks), int(r.success)])
    return js, cs


@dataclass
class ValuesResult:
    """What ``run_values`` made."""

    figure: Path
    series_json: Path
    series_csv: Path
    undisturbed: list[ValueRollout]
    disturbed: list[ValueRollout]
    loaded: Loaded


def run_values(checkpoint, task: str, *, policy_dir=None, rollouts: int = 4, disturbance: Disturbance | None = None,
               out=None, seed: int | None = None, policy_actor: bool = False, max_steps: int | None = None,
               flow_steps: int | None = None, log=print) -> ValuesResult:
    """Load, roll out (and again, disturbed, on the same seeds), plot, write the series; see the module doc.

    ``seed`` None: the evaluation seeds, so the undisturbed rollouts are ``rapolicy eval``'s first trials.
    ``flow_steps`` None: the actor's own (a flow-steps-k run rolls out with k: pass it).
    """
    task = resolve_task(task)
    seed = EVAL_SEED if seed is None else seed
    if rollouts <= 0:  # before loading anything
        raise ValueError(f"--rollouts must be positive, got {rollouts}")
    log = log or (lambda _: None)
    loaded = load(checkpoint, task, policy_dir, policy_actor)
    log(f"critic {loaded.checkpoint} (groups {loaded.counters.get('groups', '?')}); policy {loaded.policy_dir}"
        f"{' (its own actor)' if policy_actor else ' (actor from the checkpoint)'}")
    plain = value_rollouts(loaded, task, rollouts, seed, None, max_steps, flow_steps, lambda r: log(_summary(r)))
    knocked = value_rollouts(loaded, task, rollouts, seed, disturbance, max_steps, flow_steps,
                             lambda r: log(_summary(r))) if disturbance else []
    base = loaded.run_dir if loaded.run_dir is not None else Path(".")
    out_dir = Path(out) if out is not None else base / "values"
    out_dir.mkdir(parents=True, exist_ok=True)
    c = loaded.counters
    title = f"{task}: learned V(s_t), critic at group {c.get('groups', '?')} ({c.get('critic_steps', '?')} critic steps)"
    fig = plot_values(plain, knocked, out_dir / "values.png", title)
    meta = {"task": task, "checkpoint": str(loaded.checkpoint), "policy": str(loaded.policy_dir),
            "actor": "policy" if policy_actor else "checkpoint", "value": "online critic V(s_t), not the EMA target",
            "counters": loaded.counters, "seed": seed}
    js, cs = write_series(plain + knocked, out_dir, meta)
    return ValuesResult(fig, js, cs, plain, knocked, loaded)
