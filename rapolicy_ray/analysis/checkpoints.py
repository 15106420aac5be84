"""Finding what a value figure reads: a run's newest learner checkpoint, its critic and its policy."""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import torch

from ..core.spaces import PROPRIO_DIM
from ..distributed.train_loop import CHECKPOINT_FILE
from ..policy.critic import Critic, CriticConfig
from ..policy.policy import Policy, check_and_load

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
    heads = {k.split(".")[0] for k in critic_state if k.split(".")[0][1:].isdigit() and k.startswith("q")}
    every = critic_state["backbone.4.weight"].dim() == 1 if "backbone.4.weight" in critic_state else False
    return CriticConfig(hidden=int(critic_state["backbone.0.weight"].shape[0]),
                        chunk_hidden=int(critic_state["chunk.weight_hh_l0"].shape[1]), ensemble=len(heads),
                        layer_norm_every=every)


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

    from ..core.uris import sqlite_uri

    try:
        value = MlflowClient(sqlite_uri(run_dir.parent)).get_run(run_id).data.params.get("sft_checkpoint")
    except MlflowException:
        return None
    return Path(value) if value else None


def _saved(directory: Path) -> bool:
    """A policy was saved here: a non-empty directory (the framework's config.json, or a user's own format)."""
    return directory.is_dir() and any(directory.iterdir())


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
        if _saved(c):
            return c
    sft = _mlflow_sft_checkpoint(run_dir, state.get("mlflow_run_id"))
    if sft is not None and _saved(sft):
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


def load(checkpoint, task: str, policy_dir=None, policy_actor: bool = False, load_policy=None) -> Loaded:
    """Critic from ``checkpoint`` (run dir or learner.pt); policy from ``policy_dir`` or the run's own.

    The actor is the checkpoint's unless ``policy_actor``: the policy directory then supplies it too.
    ``load_policy(directory, task)``: how a policy is read (a run's ``Builder.policy``); None: the framework's.
    """
    pt, run_dir = find_checkpoint(checkpoint)
    state = load_state(pt)
    pdir = Path(policy_dir) if policy_dir is not None else find_policy(run_dir, state)
    policy = (load_policy or Policy.load)(pdir, task=task)
    critic = load_critic(state, pt, policy, pdir)
    if not policy_actor:
        try:
            check_and_load(policy.actor, state["actor"], pt)
        except ValueError:
            raise ValueError(f"{pt}: its actor does not fit policy {pdir}'s; pass --policy with the policy this "
                             "run trained from (or --policy-actor to act with the policy's own)") from None
    return Loaded(policy, critic, pt, pdir, run_dir, dict(state.get("counters", {})))
