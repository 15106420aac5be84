"""Where the vision SFT loses plug-charger: the read-out's error, or the encoder's own features (notebook §24).

    python benchmarks/learning/oracle_sft.py --features readout oracle oracle-only --seeds 0 1 2 [--trials 50]

The 10-demo vision SFT of the `default` preset reads [356 frozen encoder features, the read-out's state features
(22 numbers for plug-charger), proprio]; the state-rel preset reads the same 22 state features computed from the
sim's true state, and proprio. A diagnostic, privileged at run time and never a deployable policy: each SFT is
trained on the same demos and evaluated (as `rapolicy eval`, one torch thread, the first ``--trials`` evaluation
seeds) with the actor's state features from

- ``readout``: the shipped read-out (what `rapolicy sft --preset default` trains);
- ``oracle``: the true state in the read-out's place, in the demos and at every decision, the 356 features beside;
- ``oracle-only``: the true state's features alone (no encoder features: the state-rel preset's inputs, read by
  the vision preset's actor and SFT recipe; ``--state-recipe`` gives it the state preset's instead);
- ``readout-hold``: the shipped read-out with the static objects' entries (the socket) averaged over the episode's
  decisions so far: near the socket the read-out's error is mostly the socket's position, which the hand hides from
  the scene camera there (notebook §23.4); on the demos' frames the mean reads the socket to 0.8 mm near it (one
  frame: 2.1) and the charger against it to 1.2 mm (2.2);
- ``readout-only``: the read-out's state features alone (PolicyConfig.readout_only);
- ``oracle-train``, ``oracle-only-train``: ``oracle``'s and ``oracle-only``'s SFT on the true state, evaluated on
  the read-out: whether the read-out's error costs the fit (the demos' inputs) or the decisions (the rollout's).

The demos are recorded once (seed 0, 96 px frames, as `rapolicy sft` records them) into ``--demo-dir``.

Session 24, 07:55, registered before any cell ran (the oracle at evaluation alone moved the trained vision actors
by 1.2 of 50, notebook §23.4; the shipped vision SFT scores about 7 of 50 at seed 0, the state-rel SFT 39):
(1) the read-out's error in the demos is what the vision SFT loses: ``oracle``'s mean over seeds 0-2 at least 20 of
50; wrong if at or below 12. (2) The 356 encoder features cost little once the state is exact: ``oracle-only``
within 8 of ``oracle``'s mean.   [(1) holds: 19, 22, 19 (20.0); (2) wrong: 36, 35, 36 (35.7), 15.7 above]
07:45, before its cells ran: ``readout-hold`` lies between: its mean over seeds 0-2 at least 12 of 50; wrong if at
or below ``readout``'s mean + 1.
07:47, before their cells ran: the read-out's error costs the fit more than the decisions: ``oracle-only-train``
(the actor trained on the true state alone, then acting on the read-out alone) at least 20 of 50 over seeds 0-2
(trained and acting on the read-out alone: 6 at seed 0, notebook §22.3); wrong if at or below 10.   [neither: 15,
13, 18 (15.3)]
08:29, before its cells ran, after benchmarks/finetune_encoder.py read charger to socket to 1.4 mm (shipped: 1.8):
``readout`` with ``--encoder runs/ft-encoder/plug-charger`` at least 13 of 50 over seeds 0-2; wrong if at or below
10.7 (the shipped encoder's 9.7 + 1).   [wrong: 8, 9 at seeds 0, 1, the shipped encoder's to the trial]
08:35, before their cells ran: the better read-out helps where the 356 features do not stand in for it:
``oracle-only-train`` acting on the fine-tuned encoder's read-out at least 19 of 50 (the shipped one's 15.3); wrong
at or below 16.3. ``readout-only`` on each encoder: no prediction (the shipped one's is 3/20 at seed 0, §22.3).
[holds, just: 14, 25, 19 (19.3); readout-only: shipped 14, 13, 16, fine-tuned 9, 10, 12]
08:55, before any of it ran: ``--readout`` fitted on the 600 expert episodes and the shipped SFT start's own
decisions on 100 episodes of seeds 500,000+, each repeated 5 times (benchmarks/readout_sweep.py
--fit-policy-frames): the SFT on it (``readout``, seeds 0-2) at least 12.7 of 50 (the shipped read-out's 9.7 + 3);
wrong at or below 10.7.   [wrong: 6, 5, 10 (7.0)]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from rapolicy_ray.data.demos import column_numpy, read_demos
from rapolicy_ray.envs import TASKS
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.policy.state_features import state_features
from rapolicy_ray.workflows.evaluate import evaluate, sim_env
from rapolicy_ray.workflows.readout import ensure_state_readout, read_readout
from rapolicy_ray.workflows.sft import demo_dataset, train_sft
from rapolicy_ray.workflows.workflow import ensure_demos, ensure_encoder

from readout_on_policy import TrueState  # the same stand-in for the read-out, beside this script

FEATURES = ("readout", "oracle", "oracle-only", "readout-hold", "oracle-train", "oracle-only-train", "readout-only")
#: The state entries of objects that stay where they are (plug-charger's socket: x, y, sin, cos of its heading).
STATIC = {"plug-charger": slice(6, 10), "pick-banana": slice(6, 9)}


class HeldStatic(torch.nn.Module):
    """The read-out with the static objects' entries replaced by their mean over the episode's decisions so far
    (the socket does not move; the hand over it hides it from the scene camera): per demo row over its episode's
    rows up to it (``episodes``, in time order), at evaluation over the decisions since the bound env's reset."""

    def __init__(self, readout, static: slice):
        super().__init__()
        self.readout, self.static = readout, static
        self.task, self.scale = readout.task, readout.scale
        self.episodes: np.ndarray | None = None
        self.total, self.count = None, 0

    def bind(self, env) -> None:
        reset = env.reset

        def reset_and_forget(*a, **k):
            self.total, self.count = None, 0
            return reset(*a, **k)
        env.reset = reset_and_forget
        self.episodes = None

    def features(self, features: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        state = self.readout.state(features, proprio)
        if self.episodes is not None:
            for e in np.unique(self.episodes):
                rows = np.flatnonzero(self.episodes == e)
                part = state[rows, self.static]
                state[rows, self.static] = np.cumsum(part, 0) / np.arange(1, len(rows) + 1)[:, None]
        else:
            self.total = state[0, self.static] if self.total is None else self.total + state[0, self.static]
            self.count += 1
            state[:, self.static] = self.total / self.count
        return state_features(self.task, self.scale, state, proprio)


def build(task: str, features: str, seed: int, state_recipe: bool, encoder_dir=None, readout_file=None):
    """The default preset's policy (the shipped encoder and read-out, or ``encoder_dir``'s, or the read-out kept in
    ``readout_file``) with ``features``; its SFT config."""
    p = preset("default")
    recipe = preset("state") if state_recipe else p  # the actor and SFT recipe
    actor, sft = recipe.policy.actor, dataclasses.replace(recipe.sft, seed=seed)
    cfg = dataclasses.replace(p.policy, actor=actor, readout_only=features.startswith("oracle-only")
                              or features == "readout-only")
    probe = TASKS[task]()
    encoder = ensure_encoder(dataclasses.replace(p, policy=cfg), encoder_dir, progress=False, log=lambda *_: None)
    policy = Policy.build(task, probe.chunk_len, cfg, encoder=encoder, state_dim=probe.state_dim, seed=seed)
    ensure_state_readout(policy.encoder, task, cfg, log=lambda *_: None)
    if readout_file:
        policy.encoder.readout = read_readout(Path(readout_file), policy.encoder.base, task, cfg.state_readout)[0]
    if features == "readout-hold":
        policy.encoder.readout = HeldStatic(policy.encoder.readout, STATIC[task])
    elif features not in ("readout", "readout-only"):
        policy.encoder.readout = TrueState(policy.encoder.readout)
    return policy, sft


def one_cell(task: str, features: str, seed: int, demo_dir: Path, trials: int, state_recipe: bool,
             encoder_dir=None, readout_file=None) -> dict:
    policy, sft = build(task, features, seed, state_recipe, encoder_dir, readout_file)
    table = read_demos(demo_dir)
    source = policy.encoder.readout
    if isinstance(source, TrueState):
        source.rows = column_numpy(table, "state").astype(np.float32)
    elif isinstance(source, HeldStatic):
        source.episodes = column_numpy(table, "episode_id")
    data = demo_dataset(table, policy)
    train_sft(policy, data, sft, progress=False)
    if features.endswith("-train"):  # trained on the true state, evaluated on the read-out
        policy.encoder.readout = source = source.readout

    def make_env(task_name, pol):
        env = sim_env(task_name, pol)
        if isinstance(source, TrueState):
            source.rows, source.env = None, env
        elif isinstance(source, HeldStatic):
            source.bind(env)
        return env

    result = evaluate(policy, task, trials, progress=False, make_env=make_env)
    return {"task": task, "features": features, "seed": seed, "state_recipe": state_recipe, "trials": trials,
            "successes": result.successes, "chunks": len(data), "encoder": str(encoder_dir or "shipped"),
            "readout": readout_file}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="plug-charger")
    ap.add_argument("--features", nargs="+", choices=FEATURES, default=list(FEATURES))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--state-recipe", action="store_true", help="the state preset's actor (256 x 2) and SFT "
                    "(1,500 steps at lr 1e-3) in place of the vision preset's (512 x 3, 2,000 at 3e-4)")
    ap.add_argument("--demo-dir", default="runs/oracle-sft/demos")
    ap.add_argument("--encoder", help="an encoder directory with its read-out (`rapolicy finetune-encoder`'s "
                    "--out) in place of the shipped one")
    ap.add_argument("--readout", help="a read-out file (benchmarks/readout_sweep.py --save-readout) in place of "
                    "the encoder's own")
    ap.add_argument("--out", help="append each cell's result as a JSON line to this file")
    args = ap.parse_args()
    image_size = preset("default").policy.encoder.image_size
    demo_dir = ensure_demos(args.task, 10, args.demo_dir, image_size, 0.0, progress=False)
    for features in args.features:
        for seed in args.seeds:
            row = one_cell(args.task, features, seed, Path(demo_dir), args.trials, args.state_recipe, args.encoder,
                           args.readout)
            where = " ".join(x for x in (args.encoder, args.readout) if x)
            print(f"{features:12s} {where} seed {seed}{' (state recipe)' if args.state_recipe else ''}: "
                  f"{row['successes']}/{args.trials}", flush=True)
            if args.out:
                with open(args.out, "a") as f:
                    f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
