"""The openpi websocket policy client against a local server on 127.0.0.1 (an ephemeral port, bounded
requests): the protocol's frames, the observation and action mapping, errors, and `rapolicy eval --openpi`
on the real MuJoCo task."""

import threading
import time

import numpy as np
import pytest
from websockets.sync.server import serve

from rapolicy_ray.cli import main
from rapolicy_ray.policy.openpi import OPENPI_PRESETS, OpenPIConfig, OpenPIPolicy, PolicyServerError, pack, unpack


class Server:
    """openpi's serving loop, in miniature: metadata on connect, one answer per observation."""

    def __init__(self, actions: np.ndarray, fail_on: str | None = None):
        self.actions, self.fail_on, self.seen = actions, fail_on, []
        self.server = serve(self.handle, "127.0.0.1", 0)
        self.port = self.server.socket.getsockname()[1]
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def handle(self, ws):
        ws.send(pack({"server": "test", "action_horizon": len(self.actions)}))
        for frame in ws:
            obs = unpack(frame)
            self.seen.append(obs)
            if obs.get("prompt") == self.fail_on:
                ws.send("Traceback (most recent call last):\n  ...\nKeyError: 'observation/joint_position'")
                return
            ws.send(pack({"actions": self.actions, "policy_timing": {"infer_ms": np.float64(1.5)}}))

    def close(self):
        self.server.shutdown()


@pytest.fixture
def server():
    actions = np.linspace(-2, 2, 10 * 7, dtype=np.float32).reshape(10, 7)
    s = Server(actions, fail_on="fail")
    yield s
    s.close()


def obs(size=96, prompt="plug the charger into the socket"):
    rng = np.random.default_rng(0)
    return {"scene_rgb": rng.integers(0, 256, (size, size, 3), np.uint8),
            "wrist_rgb": rng.integers(0, 256, (size, size, 3), np.uint8),
            "proprio": np.arange(11, dtype=np.float32), "instruction": prompt}


def test_arrays_travel_as_openpi_encodes_them():
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    raw = unpack(pack({"x": a}))["x"]
    assert raw.dtype == np.float32 and np.array_equal(raw, a)
    import msgpack

    wire = msgpack.unpackb(pack({"x": a}), raw=False, strict_map_key=False)["x"]
    assert wire[b"__ndarray__"] is True and wire[b"dtype"] == "<f4" and wire[b"shape"] == [2, 3]


def test_actions_come_back_mapped_to_the_tasks_chunk_and_the_request_is_the_servers_format(server):
    policy = OpenPIPolicy(f"127.0.0.1:{server.port}", chunk_len=5)
    assert policy.metadata == {"server": "test", "action_horizon": 10}
    chunk = policy.act(obs(), np.zeros((5, 5), np.float32))
    assert chunk.shape == (5, 5) and np.array_equal(chunk, np.clip(server.actions[:5, :5], -1, 1))
    request = server.seen[-1]
    assert request["observation/image"].shape == (224, 224, 3) and request["observation/image"].dtype == np.uint8
    assert np.array_equal(request["observation/state"], np.arange(11, dtype=np.float32))
    assert request["prompt"] == "plug the charger into the socket"
    policy.close()


def test_droid_keys_and_a_too_short_chunk_is_a_clear_error(server):
    policy = OpenPIPolicy(f"ws://127.0.0.1:{server.port}", chunk_len=12, config=OPENPI_PRESETS["droid"])
    with pytest.raises(ValueError, match=r"actions of shape \(10, 7\); this task needs at least \(12, 5\)"):
        policy.act(obs())
    assert "observation/exterior_image_1_left" in server.seen[-1]
    policy.close()


def test_a_server_error_is_its_tracebacks_last_line(server):
    policy = OpenPIPolicy(f"127.0.0.1:{server.port}", chunk_len=5)
    with pytest.raises(PolicyServerError, match="failed: KeyError: 'observation/joint_position'"):
        policy.act(obs(prompt="fail"))


def test_a_dead_address_fails_in_seconds():
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.time()
    with pytest.raises(ConnectionError, match=f"no openpi policy server at ws://127.0.0.1:{port}"):
        OpenPIPolicy(f"127.0.0.1:{port}", chunk_len=5, config=OpenPIConfig(timeout_s=3.0))
    assert time.time() - t0 < 5


def test_rapolicy_eval_runs_a_served_policy_on_the_task(server, capsys):
    rc = main(["eval", "--openpi", f"127.0.0.1:{server.port}", "--task", "plug-charger", "--trials", "1", "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0 and "| plug-charger | plug the charger into the socket | 0/1" in out
    assert len(server.seen) >= 5  # one request per decision of the episode


def test_the_served_policy_records_episodes_with_the_operators_steps_marked(server, tmp_path):
    from rapolicy_ray.data.demos import column_numpy, read_demos

    rc = main(["demos", "--task", "plug-charger", "--n", "1", "--out", str(tmp_path / "rec"), "--openpi",
               f"127.0.0.1:{server.port}", "--with-operator", "--quiet"])
    assert rc == 0
    table = read_demos(tmp_path / "rec")
    served = np.clip(server.actions[:5, :5], -1, 1)
    actions, mask = column_numpy(table, "action"), column_numpy(table, "intervened")
    assert np.array_equal(actions[0], served[0]) and not mask[0]  # the served chunk acts first
    assert mask.any() and len(server.seen) >= 1
    assert column_numpy(table, "wrist_rgb").shape[1:] == (96, 96, 3)  # the served policy's camera size


def test_an_operator_can_correct_with_the_served_policy(server):
    from rapolicy_ray.config.builder import Builder
    from rapolicy_ray.config.train_config import TrainConfig
    from rapolicy_ray.envs import make_env
    from rapolicy_ray.experts.operator import OperatorConfig

    env = make_env("plug-charger", render=True, image_size=96)
    env.reset(seed=3)
    cfg = TrainConfig(operator=OperatorConfig(corrections_from=f"127.0.0.1:{server.port}"))
    op = Builder(cfg).operator(env, seed=3)
    op.reset(3)
    op.begin_decision()
    op._take_over("test", op.expert.observed_progress())  # the scripted rule decides when
    served = np.clip(server.actions[:5, :5], -1, 1)
    got = [op.act(np.zeros(5, np.float32)) for _ in range(3)]
    assert all(by for _, by in got) and np.array_equal(np.stack([a for a, _ in got]), served[:3])
