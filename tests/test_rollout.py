"""RolloutWorker without Ray: records z_t and the policy version; new weights only between decisions."""

import numpy as np

from rapolicy_ray.envs import make_env
from rapolicy_ray.experts.operator import NoOperator, OperatorConfig, SimulatedOperator
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.rollout.worker import RolloutConfig, RolloutWorker


def make(task="pick-banana", operator=None, sigma=0.0, weights=None, sink=None):
    env = make_env(task, render=False, max_steps=60)
    policy = Policy.build(env.task.name, env.task.chunk_len, preset("debug-state").policy, state_dim=env.task.state_dim)
    op = operator(env) if operator else NoOperator()
    return env, policy, RolloutWorker(env, policy, op, RolloutConfig(sigma=sigma), weights=weights, sink=sink, seed=7)


def fingerprint(policy):
    return float(policy.actor.out[1].bias.detach().sum())


def test_records_latents_versions_and_executed_actions():
    got = []
    env, policy, worker = make(sink=got.append)
    ep, stats = worker.run_episode(seed=3)
    assert got == [ep] and len(ep) == stats.decisions and stats.steps == 60 and not stats.success
    z0 = np.random.default_rng(7).standard_normal((10, 5)).astype(np.float32)
    assert np.array_equal(ep.latents[0], z0)
    # sigma = 0, no operator: the recorded chunk is F(s_t, z_t) with the STORED latent.
    pred = policy.sample(ep.features.astype(np.float32), ep.proprio, ep.latents)
    assert np.allclose(np.clip(pred, -1, 1), ep.actions, atol=2e-2)
    assert (ep.policy_version == 0).all() and not ep.intervened.any()
    assert np.array_equal(ep.features[1:], ep.next_features[:-1])
    assert stats.robot_seconds == 60 * env.config.control_period


def test_five_task_episodes_record_their_prompt_as_task_id():
    # Each five-task episode draws its prompt at reset; the transition's task_id is that prompt (as the offline
    # demos' rows are), not one index for the whole run.
    env, policy, worker = make("five-task")
    got = {worker.run_episode(seed=0, options={"prompt": k})[0].task_id for k in (1, 3)}
    assert got == {1, 3}


def test_new_weights_only_between_decisions():
    published = {"v": 0}

    def weights(current):
        published["v"] += 1  # a newer version at every asking
        state = {k: v.numpy().copy() for k, v in policy.actor_state_dict().items()}
        state["out.1.bias"][:] = published["v"]
        return published["v"], state

    env, policy, worker = make(weights=weights)
    seen = []
    step = env.step

    def spy(action):
        seen.append((worker.version, fingerprint(policy)))
        return step(action)

    env.step = spy
    ep, stats = worker.run_episode(seed=1)
    h = env.task.chunk_len
    per_chunk = [seen[i:i + h] for i in range(0, len(seen), h)]
    for k, chunk in enumerate(per_chunk):
        assert len({fp for _, fp in chunk}) == 1, "weights changed inside a chunk"
        assert chunk[0][0] == ep.policy_version[k]
    assert list(ep.policy_version) == list(range(1, len(ep) + 1))
    assert stats.policy_versions == list(range(1, len(ep) + 1))


def test_non_finite_published_weights_are_refused():
    env, policy, worker = make(weights=lambda v: (v + 1, {k: np.full(t.shape, np.nan, np.float32)
                                                          for k, t in policy.actor_state_dict().items()}))
    before = fingerprint(policy)
    ep, _ = worker.run_episode(seed=0)
    assert fingerprint(policy) == before and worker.version == 0 and np.isfinite(ep.actions).all()


def test_operator_steps_are_recorded_in_the_mask():
    env, policy, worker = make(operator=lambda e: SimulatedOperator(e, OperatorConfig(), seed=0), sigma=0.3)
    ep, stats = worker.run_episode(seed=2)
    assert stats.intervened and ep.intervened.any() and stats.operator_steps == int(ep.intervened.sum())
    assert not stats.autonomous_success



class WatchingOperator:
    """Sees a passing risk at every decision and lets each one pass (as a late person does)."""

    def reset(self, seed=None):
        self.let_pass, self.reasons = 0, []

    def begin_decision(self):
        self.let_pass += 1

    def act(self, proposed):
        return proposed, False


def test_an_episode_reports_the_risks_its_operator_let_pass():
    env, policy, worker = make(operator=lambda e: WatchingOperator())
    _, stats = worker.run_episode(seed=1)
    assert stats.let_pass == stats.decisions > 0 and not stats.intervened
