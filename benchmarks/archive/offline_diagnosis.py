"""The offline diagnosis of the notebook §4: a fixed replay of SFT + operator episodes, actor trained on chosen rows.

    python benchmarks/learning/offline_diagnosis.py EPISODES VARIANTS [ROWS:MASK,...]

e.g. `300 sft,default intervened:step,clean:all`; writes the replay under runs/diag.
"""
import sys, time, dataclasses
from pathlib import Path
import numpy as np, torch
torch.set_num_threads(1)
from rapolicy_ray.envs import make_env, EnvConfig, PROPRIO_DIM
from rapolicy_ray.experts.operator import SimulatedOperator, OperatorConfig
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.workflows.evaluate import evaluate
from rapolicy_ray.rollout.worker import RolloutWorker, RolloutConfig
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.schema import Dims
from rapolicy_ray.learner.learner import Learner, LearnerConfig
from rapolicy_ray.policy.critic import CriticConfig
from rapolicy_ray.method.losses import LossConfig

TASK = "plug-charger"
CK = "runs/sft-state/plug-charger-10/policy"
D = Path("runs/diag")
def load():
    return Policy.load(CK, task=TASK)

def collect(n, out):
    pol = load()
    env = make_env(TASK, EnvConfig(render=False))
    op = SimulatedOperator(env, OperatorConfig(), seed=0)
    dims = Dims(pol.feature_dim, PROPRIO_DIM, pol.chunk_len, pol.action_dim)
    buf = ReplayBuffer(dims, out, shard_rows=4096)
    w = RolloutWorker(env, pol, op, RolloutConfig(), sink=buf.add_episode, seed=0)
    s = {"succ": 0, "auto": 0, "int": 0}
    t0 = time.time()
    for k in range(n):
        ep, st = w.run_episode(k)
        s["succ"] += st.success; s["auto"] += st.autonomous_success; s["int"] += st.intervened
    print("collected", n, s, "online", buf.online_size, "demo", buf.demo_size, f"{time.time()-t0:.0f}s", flush=True)
    return buf

def pick(buf, n, bs, which):
    b = buf.sample(2 * n, bs)
    if which is None:
        return {k: v[:n] for k, v in b.items()}
    m = b["is_demo"].reshape(-1) == (which == "demo")
    return {k: v.reshape(2 * n * bs, *v.shape[2:])[m].reshape(n, bs, *v.shape[2:]) for k, v in b.items()}

def run(name, lcfg, groups, evals, trials=60, buf=None, which=None):
    pol = load()
    L = Learner(pol.actor, pol.feature_dim, PROPRIO_DIM, lcfg, seed=0)
    L.critic_steps = 0
    res = []
    n = lcfg.critic_updates + lcfg.actor_updates
    if 0 in evals:
        r = evaluate(pol, TASK, trials, progress=False); print(name, "group 0 succ", r.successes, "/", trials, flush=True)
    for g in range(1, groups + 1):
        buf.begin_group()
        m = L.update_group(pick(buf, n, lcfg.batch_size, which))
        if g in evals:
            r = evaluate(pol, TASK, trials, progress=False)
            res.append((g, r.successes))
            print(name, "group", g, "succ", r.successes, "/", trials, {k: round(v, 3) for k, v in m.items() if "/" in k and "time" not in k and "learner" not in k}, flush=True)
    return res

if __name__ == "__main__":
    buf = collect(int(sys.argv[1]), D / f"replay-{int(time.time())}")
    base = LearnerConfig(critic=CriticConfig(hidden=64, chunk_hidden=32), batch_size=64, critic_warmup=200)
    variants = {
        "default": base,
        "lr3e-5": dataclasses.replace(base, lr=3e-5),
        "bc_beta1e6": dataclasses.replace(base, losses=LossConfig(beta=1e6)),
    }
    bc = dataclasses.replace(base, losses=LossConfig(beta=1e6))
    runs = {"sft": (base, None, {0}), "bc-demo": (bc, "demo", {30, 110}), "bc-online": (bc, "online", {30, 110}),
            "default": (base, None, {30, 110}), "lr3e-5": (dataclasses.replace(base, lr=3e-5), None, {30, 110}),
            "bc-demo-lr3e-5": (dataclasses.replace(bc, lr=3e-5), "demo", {30, 110})}
    for name in sys.argv[2].split(","):
        c, w, ev = runs[name]
        run(name, c, max(ev), ev, buf=buf, which=w)

def bc_masked(name, rows, groups=110, evals=(30, 110), lr=3e-4, trials=60, buf=None, step_mask=False, bs=64):
    """Plain BC of F(s, z_stored) on chosen rows (no critic)."""
    pol = load()
    opt = torch.optim.Adam(pol.actor.parameters(), lr=lr)
    store = buf.store
    allrows = np.arange(store.base, store.end)
    cols = store.take(allrows)
    iv = cols["intervened"].reshape(len(allrows), -1)
    sel = {"clean": ~iv.any(1), "intervened": iv.any(1), "all": np.ones(len(allrows), bool)}[rows]
    idx = np.nonzero(sel)[0]
    print(name, "rows", len(idx), flush=True)
    rng = np.random.default_rng(0)
    T = {k: torch.from_numpy(np.ascontiguousarray(v)).float() for k, v in cols.items() if k in ("features", "proprio", "latents", "actions", "intervened")}
    for g in range(1, groups + 1):
        for _ in range(5):
            i = torch.from_numpy(idx[rng.integers(0, len(idx), bs)])
            pred = pol.actor.sample(T["features"][i], T["proprio"][i], T["latents"][i], 1)
            e2 = ((pred - T["actions"][i]) ** 2).sum(-1)
            m = T["intervened"][i] if step_mask else torch.ones_like(e2)
            loss = (e2 * m).sum() / m.sum().clamp(min=1)
            opt.zero_grad(); loss.backward(); opt.step()
        if g in evals:
            r = evaluate(pol, TASK, trials, progress=False)
            print(name, "group", g, "succ", r.successes, "/", trials, "loss", float(loss), flush=True)

if __name__ == "__main__" and len(sys.argv) > 3:
    for spec in sys.argv[3].split(","):
        rows, mask = spec.split(":")
        bc_masked(f"bcm-{spec}", rows, buf=buf, step_mask=mask == "step")
