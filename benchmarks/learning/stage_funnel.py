"""Where policies fail: the stages each episode reaches (notebook §17, §20).

    python benchmarks/learning/stage_funnel.py TASK POLICY_DIR|expert [POLICY_DIR ...] [--trials 50] [--png PATH]
        [--record FILE] [--gripper-hysteresis H]
    python benchmarks/learning/stage_funnel.py TASK RECORD [RECORD ...] --redraw --png PATH   # the PNG from records

Over the evaluation seeds (z ~ N(0, I) from the trial's seed, no exploration noise, no operator, as
`rapolicy eval`), every control step is checked against the task's stages; an episode counts for a stage
if the stage held at any step. Prints one row per policy and, for stack-blocks, how close the yellow block
came to a stack (the smallest centre distance and yaw error while it hung one block height above the green
one); for wipe-whiteboard, the share of marks left; for both, how close the hand came to a grasp; for
plug-charger, how far the prong was from the hole's axis, and turned from its heading, near the rim. It also
counts the episodes in which the operator's rule (the expert's ``risk``, as ``experts.operator`` calls it each
step) would have taken over, and of them the ones that succeeded anyway. For the tasks that carry an object
(pick-banana, stack-blocks; issue 43's release rate), per carried step: the gripper command open, near its threshold,
and the object dropped. ``expert`` runs the scripted expert. The PNG draws the funnel.
"""
from __future__ import annotations

import argparse
import json
import math
import textwrap
from pathlib import Path

import numpy as np

from rapolicy_ray.envs import make_env
from rapolicy_ray.envs.chunking import closed_loop, play_episode
from rapolicy_ray.envs.sim import wrap_angle
from rapolicy_ray.envs.tasks.banana import BASKET_INNER, RADIUS as BANANA_RADIUS
from rapolicy_ray.envs.tasks.plug import SEAT_ANGLE, SEAT_XY
from rapolicy_ray.envs.tasks.stack import BLOCK
from rapolicy_ray.experts import make_expert
from rapolicy_ray.policy.policy import Policy, evaluation_latent
from rapolicy_ray.workflows.evaluate import EVAL_SEED, env_config, one_thread


def hand_to(sim, body: str, period: float) -> dict:
    """The hand's xy distance (mm) to ``body`` while the fingertips are low enough to grasp it, and the yaw error
    (deg, modulo the grasp's symmetry) while also within 1 cm: what a grasp needs."""
    d = sim.tcp - sim.pos(body)
    low = d[2] < 0.02
    xy = float(np.linalg.norm(d[:2])) * 1000
    yaw = abs(math.degrees(wrap_angle(sim.tcp_yaw - sim.yaw(body), period)))
    return {"hand xy to object, low (mm)": xy if low else math.inf,
            "hand yaw error, low within 1 cm (deg)": yaw if low and xy < 10 else math.inf}


def stack_probe(sim, task) -> dict:
    """Stages and closeness of stack-blocks at this step (base.stacked: 1 cm, 12 deg, 6 mm of height)."""
    y, g = sim.pos("yellow_block"), sim.pos("green_block")
    held = sim.grasped("yellow_block")
    high = y[2] - g[2] > BLOCK - 0.006  # the yellow block's bottom at or above the green one's top
    xy = float(np.linalg.norm(y[:2] - g[:2]))
    yaw = abs(math.degrees(wrap_angle(sim.yaw("yellow_block") - sim.yaw("green_block"), math.pi / 2)))
    return {"stages": {"grasped": held, "lifted": held and y[2] > 1.5 * BLOCK,
                       "over green (2 cm)": high and xy < 0.02, "centred (1 cm)": high and xy < 0.01,
                       "centred and square": high and xy < 0.01 and yaw < 12},
            "near": {**hand_to(sim, "yellow_block", math.pi / 2),
                     "block over green, centre distance (mm)": xy * 1000 if high else math.inf,
                     "block over green within 2 cm, yaw error (deg)": yaw if high and xy < 0.02 else math.inf}}


def wipe_probe(sim, task) -> dict:
    f = task.erased_fraction
    return {"stages": {"grasped": sim.grasped("eraser"), "wiping": task.wiping(sim),
                       "erased 30%": f >= 0.3, "erased 60%": f >= 0.6},
            "near": {**hand_to(sim, "eraser", math.pi), "marks left (share)": 1.0 - f}}


def plug_probe(sim, task) -> dict:
    """Stages of plug-charger at this step: the prong over the socket, at the rim within the seat's 4 mm, square
    to it (the seat's 10 deg), 1 cm into the hole (depth: of the prong's tip below the rim; plug.alignment)."""
    depth, xy, heading, tilt = task.alignment(sim)
    rim = depth >= -0.005
    square = heading < SEAT_ANGLE and tilt < SEAT_ANGLE
    near_rim = depth >= -0.01
    return {"stages": {"over the socket (2 cm)": depth >= -0.02 and xy < 0.02, "at the rim (4 mm)": rim and xy < SEAT_XY,
                       "at the rim and square": rim and xy < SEAT_XY and square,
                       "1 cm in": depth >= 0.01 and xy < SEAT_XY},
            "near": {"prong off the hole's axis, within 1 cm of the rim (mm)": xy * 1000 if near_rim else math.inf,
                     "heading error within 1 cm of the rim (deg)": math.degrees(heading) if near_rim else math.inf}}


def banana_probe(sim, task) -> dict:
    """Stages of pick-banana at this step: grasped, lifted 3 cm, held within 3 cm of the basket (xy)."""
    b, held = sim.pos("banana"), sim.grasped("banana")
    to_basket = float(np.linalg.norm(b[:2] - sim.pos("basket")[:2]))
    return {"stages": {"grasped": held, "lifted (3 cm)": held and b[2] > 0.03 + BANANA_RADIUS,
                       "held over the basket (3 cm)": held and to_basket < 0.03},
            "near": {**hand_to(sim, "banana", math.pi), "banana to basket (mm)": to_basket * 1000}}


PROBES = {"stack-blocks": stack_probe, "wipe-whiteboard": wipe_probe, "plug-charger": plug_probe,
          "pick-banana": banana_probe}


def is_carried(sim, obj: str, goal: str, lifted: float, half: tuple[float, float]) -> bool:
    """``obj`` held, lifted ``lifted`` m, its centre not yet over ``goal``'s footprint (within ``half`` m of its centre
    in x and y): letting go now drops it outside (issue 43: the object let go while carried)."""
    p, g = sim.pos(obj), sim.pos(goal)
    over = abs(p[0] - g[0]) < half[0] and abs(p[1] - g[1]) < half[1]
    return bool(sim.grasped(obj) and p[2] > lifted and not over)


#: The tasks that carry an object to a place: (the object, where it goes, the lift and the footprint of is_carried:
#: the basket's inside, the green block's 2 cm).
CARRIED = {"pick-banana": ("banana", "basket", 0.03 + BANANA_RADIUS, BASKET_INNER),
           "stack-blocks": ("yellow_block", "green_block", 1.5 * BLOCK, (0.02, 0.02))}
#: A gripper command within this of the open/close threshold (0: action[4] > 0 closes) counts as near it.
NEAR_THRESHOLD = 0.25


class Tracker:
    """The stages that held at some step of the episode, the closest approach, and why the operator's rule
    (``risk``: the expert's ``risk`` on this episode's memory) would have taken over, had one been watching
    (an ``on_step`` hook)."""

    def __init__(self, env, probe, risk=None, carried=None):
        self.env, self.probe, self.reached, self.near, self.risk, self.summons = env, probe, {}, {}, risk, set()
        #: Per carried step (carried before its action): the steps, the open commands, those near the threshold, and
        #: the drops (no longer grasped after it).
        self.carried, self.was_carried = carried, False
        self.carry = {"carried steps": 0, "open commands": 0, "near the threshold": 0, "drops": 0}

    def __call__(self, action=None, *_):
        if self.carried is not None:
            if self.was_carried:
                grip = float(action[4])
                self.carry["carried steps"] += 1
                self.carry["open commands"] += grip <= 0
                self.carry["near the threshold"] += abs(grip) < NEAR_THRESHOLD
            now = is_carried(self.env.sim, *self.carried)
            self.carry["drops"] += self.was_carried and not self.env.sim.grasped(self.carried[0])
            self.was_carried = now
        why = self.risk() if self.risk is not None else ""
        if why:
            self.summons.add(why)
        p = self.probe(self.env.sim, self.env.task)
        for k, v in p["stages"].items():
            self.reached[k] = self.reached.get(k, False) or bool(v)
        for k, v in p["near"].items():
            self.near[k] = min(self.near.get(k, math.inf), v)


def run(task: str, policy_dir: str, trials: int, hysteresis: float = 0.0) -> dict:
    """Stage counts, closest approaches and successes of one policy (or the expert) over ``trials`` seeds, on one
    torch thread as ``evaluate`` runs (a run's final evaluation and this one agree episode by episode);
    ``hysteresis``: the robot's gripper dead band (``EnvConfig.gripper_hysteresis``)."""
    with one_thread():
        return _run(task, policy_dir, trials, hysteresis)


def _run(task: str, policy_dir: str, trials: int, hysteresis: float) -> dict:
    policy = None if policy_dir == "expert" else Policy.load(policy_dir, task=task)
    # Cameras only for a policy that reads them.
    env = make_env(task, env_config(policy).replace(gripper_hysteresis=hysteresis))
    expert = make_expert(env)
    counts, nears, wins, summons, carry = {}, [], 0, {}, {}
    for i in range(trials):
        seed = EVAL_SEED + i
        rng = np.random.default_rng(seed)
        obs, _ = env.reset(seed=seed)
        if policy is None:
            expert.reset(seed)
        memory = {}  # the operator's rule keeps the last step in it (experts.operator)
        track = Tracker(env, PROBES[task], risk=lambda: expert.risk(memory), carried=CARRIED.get(task))
        act = closed_loop(expert.act) if policy is None else (lambda o: policy.act(o, evaluation_latent(policy, rng)))
        r = play_episode(env, obs, act, on_step=track)
        wins += bool(r.info["success"])
        for k, v in track.reached.items():
            counts[k] = counts.get(k, 0) + v
        nears.append(track.near)
        won = {"any, in a success"} if track.summons and r.info["success"] else set()
        for why in track.summons | ({"any"} if track.summons else set()) | won:
            summons[why] = summons.get(why, 0) + 1
        for k, v in {**track.carry, "episodes with a drop": track.carry["drops"] > 0}.items():
            carry[k] = carry.get(k, 0) + int(v)
    env.close()
    return {"policy": policy_dir, "gripper_hysteresis": hysteresis, "counts": counts, "near": nears, "success": wins,
            "trials": trials, "would_summon": summons, **({"carry": carry} if task in CARRIED else {})}


def report(rows: list[dict]) -> None:
    stages = list(rows[0]["counts"])
    print("| policy | " + " | ".join(stages) + " | success |")
    print("| --- " * (len(stages) + 2) + "|")
    for r in rows:
        print(f"| {r['policy']} | " + " | ".join(f"{r['counts'][s]}/{r['trials']}" for s in stages)
              + f" | {r['success']}/{r['trials']} |")
    print("Episodes in which the operator's rule would have taken over (none acted; its reasons):")
    for r in rows:
        why = ", ".join(f"{k} {v}" for k, v in sorted(r["would_summon"].items()) if not k.startswith("any"))
        why += f"; in episodes that succeeded: {r['would_summon'].get('any, in a success', 0)}"
        print(f"- {r['policy']}: {r['would_summon'].get('any', 0)}/{r['trials']} ({why})")
    if "carry" in rows[0]:
        print("While the object was carried (held, lifted, not yet over its place): per carried step, the gripper "
              f"command open, within {NEAR_THRESHOLD} of the threshold, and the object dropped:")
    for r in rows if "carry" in rows[0] else []:
        c, n = r["carry"], max(r["carry"]["carried steps"], 1)
        print(f"- {r['policy']}: {c['carried steps']} carried steps; open {c['open commands'] / n:.1%}, near the "
              f"threshold {c['near the threshold'] / n:.1%}, dropped {c['drops'] / n:.1%} "
              f"({c['drops']} drops in {c['episodes with a drop']} of {r['trials']} episodes)")
    print("Closest approach per episode (median over the episodes where it occurred; n of them):")
    for r in rows:
        parts = []
        for k in r["near"][0]:
            v = np.array([n[k] for n in r["near"]])
            v = v[np.isfinite(v)]
            parts.append(f"{k} {np.median(v):.1f} (n={len(v)})" if len(v) else f"{k} - (n=0)")
        print(f"- {r['policy']}: " + "; ".join(parts))


def label(policy: str) -> str:
    """A policy's name in the legend: its run's cell (RUN/run/final_policy), or the start's directory."""
    parts = Path(policy).parts
    if parts[-2:] == ("run", "final_policy"):
        return parts[-3]
    return "SFT start: " + "/".join(parts[-3:-1]) if len(parts) >= 3 else policy


def draw(task: str, rows: list[dict], path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = list(rows[0]["counts"]) + ["success"]
    fig, ax = plt.subplots(figsize=(10, 4.2 + 0.2 * len(rows)))
    width = 0.8 / len(rows)
    for j, r in enumerate(rows):
        vals = [r["counts"][s] for s in stages[:-1]] + [r["success"]]
        ax.bar(np.arange(len(stages)) + j * width, np.array(vals) / r["trials"], width, label=label(r["policy"]))
    ax.set_xticks(np.arange(len(stages)) + 0.4 - width / 2, [textwrap.fill(s, 14) for s in stages], fontsize=8)
    ax.set_ylabel("share of episodes reaching the stage")
    ax.set_title(f"{task}: the stages each episode reaches ({rows[0]['trials']} evaluation seeds)")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task", choices=sorted(PROBES))
    ap.add_argument("policies", nargs="+", help="policy directories, or 'expert'")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--gripper-hysteresis", type=float, default=0.0,
                    help="the robot's gripper dead band (EnvConfig.gripper_hysteresis; 0: the paper's robot)")
    ap.add_argument("--png", default=None, help="where to draw the funnel")
    ap.add_argument("--record", default=None, help="also write each policy's counts (JSON, one per line) here")
    ap.add_argument("--redraw", action="store_true", help="POLICIES are records written by --record: draw them")
    args = ap.parse_args()
    if args.redraw:
        draw(args.task, [json.loads(line) for f in args.policies for line in Path(f).read_text().splitlines()],
             args.png)
        return
    rows = [run(args.task, p, args.trials, args.gripper_hysteresis) for p in args.policies]
    if args.record:  # before the report: a reader that closes the pipe (| head) must not cost the record
        Path(args.record).parent.mkdir(parents=True, exist_ok=True)
        Path(args.record).write_text("".join(json.dumps({k: v for k, v in r.items() if k != "near"}) + "\n"
                                             for r in rows))
    report(rows)
    if args.png:
        draw(args.task, rows, args.png)


if __name__ == "__main__":
    main()
