"""The weight path's two ends on a real local Ray: the learner's Publisher and the rollout's WeightPoller, around the
project's WeightStore actor."""

import time

import numpy as np
import pytest

from rapolicy_ray.distributed.remote import ray_actors
from rapolicy_ray.distributed.weights import Publisher, WeightPoller


def store(ray):
    return ray_actors()[0].remote()


def test_a_publication_is_the_state_as_it_was_when_published(ray_local):
    s = store(ray_local)
    pub, state = Publisher(s), {"w": np.zeros(300_000, np.float32), "b": np.zeros(3, np.float32)}
    pub.publish(1, state)
    state["w"][:] = 7.0  # the next update changes the live parameters in place: no copy was taken before
    state["b"][:] = 7.0
    pub.flush()
    version, refs, _ = ray_local.get(s.latest.remote(0))
    got = ray_local.get(refs[0])
    assert version == 1 and not got["w"].any() and not got["b"].any()


def test_the_store_holds_the_newest_once_flushed_and_one_publication_is_in_flight(ray_local):
    s = store(ray_local)
    pub = Publisher(s)
    for v in (1, 2, 3):
        pub.publish(v, {"w": np.full(10, v, np.float32)})
        assert pub._pending is not None  # the learner did not wait for this one
    pub.flush()
    assert pub._pending is None and ray_local.get(s.current_version.remote()) == 3


def test_the_poller_never_waits_and_hands_over_each_newer_version_once(ray_local):
    s = store(ray_local)
    poll = WeightPoller(s)
    assert poll(0) is None  # the question is asked now, answered at a later decision
    ray_local.get(s.publish.remote(4, {"w": np.full(1_000_000, 4, np.float32)}))
    got, deadline = None, time.time() + 30
    while got is None and time.time() < deadline:
        got = poll(0)
        time.sleep(0.01)
    assert got is not None and got[0] == 4 and (got[1]["w"] == 4).all() and len(poll.latencies) == 1
    for _ in range(20):  # nothing newer than what the robot holds: nothing handed over again
        assert poll(4) is None
        time.sleep(0.01)


class Learning:
    """A learner's process: publishes through its own Publisher (the copy it puts is its own)."""

    def __init__(self, store):
        self.publisher = Publisher(store)

    def publish(self, version, flush):
        self.publisher.publish(version, {"w": np.full(500_000, version, np.float32)})
        if flush:
            self.publisher.flush()


def test_a_flushed_version_outlives_its_learner_and_a_lost_one_is_skipped(ray_local):
    s, actor = store(ray_local), ray_local.remote(num_cpus=0)(Learning)
    first = actor.remote(s)
    ray_local.get(first.publish.remote(1, True))
    ray_local.kill(first)
    _, refs, _ = ray_local.get(s.latest.remote(0))
    assert (ray_local.get(refs[0])["w"] == 1).all()  # the store's own copy: the learner is gone
    second = actor.remote(s)
    ray_local.get(second.publish.remote(2, False))  # named by reference only, then its owner dies
    ray_local.kill(second)
    time.sleep(1.0)
    poll = WeightPoller(s)
    for _ in range(100):
        assert poll(1) is None  # never the lost version, never an exception in the robot's loop
        if poll.lost:
            break
        time.sleep(0.05)
    assert [v for v, _ in poll.lost] == [2]


def test_a_bfloat16_publication_is_half_the_bytes_and_reaches_the_robot_as_float32(ray_local):
    import torch

    from rapolicy_ray.core.wire import encode

    s = store(ray_local)
    ray_local.get(s.current_version.remote())  # the store is up (its start is not the poller's latency)
    poll = WeightPoller(s)
    live = {"w": torch.randn(200_000) * 3, "steps": torch.arange(4)}  # a float tensor and an integer buffer
    sent = encode(live, "bfloat16")
    assert sum(a.nbytes for a in sent.values()) == 200_000 * 2 + 4 * 8  # floats halved, the integers as they are
    pub = Publisher(s)
    pub.publish(1, sent)
    got, deadline = None, time.time() + 30
    while got is None and time.time() < deadline:
        got = poll(0)
        time.sleep(0.01)
    w = got[1]["w"]
    assert got[0] == 1 and set(got[1]) == {"w", "steps"} and w.dtype == np.float32
    assert np.array_equal(w, live["w"].to(torch.bfloat16).float().numpy())  # torch's rounding, widened exactly
    assert not np.array_equal(w, live["w"].numpy()) and np.allclose(w, live["w"].numpy(), rtol=2 ** -8)
    assert np.array_equal(got[1]["steps"], np.arange(4))
    # The run's end: the same version again at full precision, for the driver's final policy.
    pub.flush(encode(live))
    _, refs, _ = ray_local.get(s.latest.remote(0))
    assert np.array_equal(ray_local.get(refs[0])["w"], live["w"].numpy())


def test_an_unknown_wire_dtype_is_refused_with_the_valid_ones():
    import torch

    from rapolicy_ray.core.wire import encode

    with pytest.raises(ValueError, match="publish_dtype 'float16': must be one of float32, bfloat16"):
        encode({"w": torch.zeros(2)}, "float16")


def test_the_robot_loads_a_version_from_the_stores_read_only_arrays_without_copying_them_first():
    import tracemalloc
    import warnings

    import torch

    from rapolicy_ray.policy.config import preset
    from rapolicy_ray.policy.policy import Policy

    build = lambda seed: Policy.build("plug-charger", 5, preset("state").policy, state_dim=10,
                                      seed=seed)
    sent = {k: v.detach().numpy().copy() for k, v in build(1).actor.state_dict().items()}
    for a in sent.values():
        a.setflags(write=False)  # as ray.get gives them
    robot = build(2)
    tracemalloc.start()  # numpy reports its allocations to it: a copy of each array first would count every byte
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nor may torch's warning on read-only arrays reach the robot's log
        robot.load_actor_state_dict(sent)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 0.05 * sum(a.nbytes for a in sent.values())
    got = robot.actor.state_dict()
    assert all(torch.equal(got[k], torch.from_numpy(sent[k])) for k in sent)
    assert all(got[k].data_ptr() != torch.from_numpy(sent[k]).data_ptr() for k in sent)  # its own tensors, copied in
