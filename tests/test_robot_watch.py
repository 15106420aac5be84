"""The robot watch (distributed/robot_watch.py) on a real local Ray: real actors whose answer is held back stand in
for a robot whose node is gone; the watch's clock is the test's, so the seconds are exact."""

import time

import pytest

from rapolicy_ray.distributed.robot_watch import FIRST_START_GIVE_UP_S, FIRST_START_S, REPORT_AFTER_S, RobotLost, \
    RobotWatch


class SlowRobot:
    """Answers ``node_id`` after ``delay`` seconds (a second thread: ``hold`` changes it while one is held)."""

    def __init__(self, delay: float = 0.0):
        self.delay = delay

    def node_id(self) -> str:
        import ray

        time.sleep(self.delay)
        return ray.get_runtime_context().get_node_id()

    def hold(self, delay: float) -> None:
        self.delay = delay


def robot(ray, delay=0.0):
    return ray.remote(num_cpus=0, max_concurrency=2)(SlowRobot).remote(delay)


def settle(watch, now, until, timeout_s=30.0):
    """Poll with the clock at ``now[0]`` until ``until()`` holds (real answers take real milliseconds)."""
    t0 = time.time()
    while not until():
        watch.poll()
        assert time.time() - t0 < timeout_s, "the watch's question was never answered"
        time.sleep(0.05)


def test_a_robot_that_stops_answering_is_reported_then_given_up_on(ray_local):
    now, lines = [0.0], []
    a = robot(ray_local)
    watch = RobotWatch([a], {"sim": 1.0}, 15.0, "go on with --resume", lines.append, clock=lambda: now[0])
    settle(watch, now, lambda: 0 in watch.node)
    ray_local.get(a.hold.remote(3600.0))
    watch.poll()  # the question that will not be answered
    now[0] += REPORT_AFTER_S - 1
    watch.poll()
    assert lines == [] and watch.lost() == []
    now[0] += 2
    watch.poll()
    assert len(lines) == 1 and "robot 0 (on node" in lines[0] and "{'sim': 1.0}" in lines[0]
    assert "15 s (robot_lost_after_s)" in lines[0] and watch.lost() == [0]
    now[0] += 15
    with pytest.raises(RobotLost, match=r"robot 0 has not answered for \d+ s, past 15 s .*go on with --resume"):
        watch.poll()
    ray_local.kill(a)


def test_a_robot_back_before_the_limit_is_said_back(ray_local):
    now, lines = [0.0], []
    a = robot(ray_local)
    watch = RobotWatch([a], {}, 15.0, "resume", lines.append, clock=lambda: now[0])
    settle(watch, now, lambda: 0 in watch.node)
    ray_local.get(a.hold.remote(1.0))
    watch.poll()
    now[0] += REPORT_AFTER_S + 1
    watch.poll()
    assert watch.lost() == [0]
    settle(watch, now, lambda: watch.lost() == [])
    assert "robot 0 is back on node" in lines[-1]
    ray_local.kill(a)


def test_a_first_start_is_waited_for_longer_than_a_lost_robot(ray_local):
    now, lines = [0.0], []
    a = robot(ray_local, delay=3600.0)
    watch = RobotWatch([a], {"sim": 1.0}, 15.0, "resume", lines.append, clock=lambda: now[0])
    watch.poll()
    now[0] += FIRST_START_S + 1
    watch.poll()  # reported, not given up on: robot_lost_after_s is for a robot that was there
    assert "robot 0 has not started after" in lines[0] and f"{FIRST_START_GIVE_UP_S:g} s (a first start)" in lines[0]
    now[0] += FIRST_START_GIVE_UP_S
    with pytest.raises(RobotLost, match="past 600 s"):
        watch.poll()
    ray_local.kill(a)
