"""The policy: frozen encoder, flow actor, checkpoints, SFT."""

import json

import numpy as np
import pytest
import torch

from rapolicy_ray.data.demos import read_demos
from rapolicy_ray.data.record import record_demos
from rapolicy_ray.envs import PROPRIO_DIM, TASKS, EnvConfig, make_env
from rapolicy_ray.method.flow_matching import flow_matching_loss
from rapolicy_ray.policy.config import SFTConfig, preset
from rapolicy_ray.policy.encoder import VisionLanguageEncoder
from rapolicy_ray.workflows.evaluate import evaluate
from rapolicy_ray.policy.language import PromptBank, token_embeddings
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.workflows.sft import demo_dataset, one_step_error, train_sft

DEBUG = preset("debug").policy
FIVE = list(TASKS["five-task"].prompts)


@pytest.fixture(scope="module")
def bank():
    """The real MiniLM token embeddings of the five-task prompts (loaded once)."""
    return PromptBank(token_embeddings(FIVE + ["plug the charger into the socket"]))


@pytest.fixture
def vision_policy(bank):
    enc = VisionLanguageEncoder(DEBUG.encoder, bank)
    return Policy.build("plug-charger", 5, DEBUG, encoder=enc)


def observe(task="plug-charger", seed=0, size=32, prompt=None):
    env = make_env(task, EnvConfig(image_size=size))
    obs, _ = env.reset(seed=seed, options={"prompt": prompt} if prompt is not None else None)
    env.close()
    return obs


def test_shapes_and_dtypes(vision_policy):
    obs = [observe(seed=s) for s in range(3)]
    f = vision_policy.encode(obs)
    assert f.shape == (3, vision_policy.feature_dim) and f.dtype == np.float32
    z = np.random.default_rng(0).standard_normal((3, 5, 5)).astype(np.float32)
    a = vision_policy.sample(f, np.stack([o["proprio"] for o in obs]), z)
    assert a.shape == (3, 5, 5) and a.dtype == np.float32
    assert vision_policy.act(obs[0], z[0]).shape == (5, 5)
    with pytest.raises(ValueError, match="expects 32x32x3"):
        vision_policy.encode([observe(size=48)])


def test_sample_is_deterministic_given_z_and_one_step_is_euler(vision_policy):
    actor = vision_policy.actor
    f, p = torch.randn(4, vision_policy.feature_dim), torch.randn(4, 11)
    z = torch.randn(4, 5, 5)
    a1, a2 = actor.sample(f, p, z, 1), actor.sample(f, p, z, 1)
    assert torch.equal(a1, a2)
    assert not torch.allclose(a1, actor.sample(f, p, torch.randn(4, 5, 5), 1))
    closed = z + actor.velocity(f, p, z, torch.zeros(4))
    assert torch.allclose(a1, closed, atol=1e-6)
    x = z + 0.5 * actor.velocity(f, p, z, torch.zeros(4))
    two = x + 0.5 * actor.velocity(f, p, x, torch.full((4,), 0.5))
    assert torch.allclose(actor.sample(f, p, z, 2), two, atol=1e-6)


def test_flow_matching_loss_decreases_on_a_fixed_batch(vision_policy):
    torch.manual_seed(0)
    f, p, a = torch.randn(32, vision_policy.feature_dim), torch.randn(32, 11), torch.rand(32, 5, 5) * 2 - 1
    opt = torch.optim.Adam(vision_policy.trainable_parameters(), lr=3e-3)
    losses = []
    for i in range(80):
        loss = flow_matching_loss(vision_policy.actor, f, p, a, generator=torch.Generator().manual_seed(i % 4))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:10])


def test_encoder_is_frozen_no_gradient_reaches_it(vision_policy):
    obs = observe()
    wrist = torch.from_numpy(obs["wrist_rgb"][None].copy())
    scene = torch.from_numpy(obs["scene_rgb"][None].copy())
    feats = vision_policy.encoder(wrist, scene, vision_policy.encoder.prompts.index([obs["instruction"]]))
    loss = flow_matching_loss(vision_policy.actor, feats, torch.zeros(1, 11), torch.zeros(1, 5, 5))
    loss.backward()
    assert not feats.requires_grad
    assert all(p.grad is None and not p.requires_grad for p in vision_policy.encoder.parameters())
    assert all(p.grad is not None for p in vision_policy.actor.parameters())
    enc_ids = {id(p) for p in vision_policy.encoder.parameters()}
    assert not enc_ids & {id(p) for p in vision_policy.trainable_parameters()}


def test_the_features_carry_each_cameras_keypoint_channels_as_they_are(bank):
    """EncoderConfig.keypoint_features: the first channels' soft-argmax (x, y) of each camera sit after the two
    cameras' features, before the instruction's; the plain forward and the keypoint forward give the same vector."""
    import dataclasses

    k = DEBUG.encoder.keypoint_features
    enc = VisionLanguageEncoder(DEBUG.encoder, bank)
    obs = [observe(seed=s) for s in (0, 1)]
    wrist = torch.from_numpy(np.stack([o["wrist_rgb"] for o in obs]))
    scene = torch.from_numpy(np.stack([o["scene_rgb"] for o in obs]))
    idx = bank.index([o["instruction"] for o in obs])
    with torch.no_grad():
        feats, points = enc.forward_with_keypoints(wrist, scene, idx)
        plain = enc(wrist, scene, idx)
    d = 2 * DEBUG.encoder.camera_dim
    assert k > 0 and feats.shape[1] == enc.feature_dim == d + 4 * k + DEBUG.encoder.language_dim
    torch.testing.assert_close(feats[:, d:d + 2 * k], points["wrist"][:, :k].flatten(1))
    torch.testing.assert_close(feats[:, d + 2 * k:d + 4 * k], points["scene"][:, :k].flatten(1))
    torch.testing.assert_close(plain, feats)
    torch.testing.assert_close(feats[:, enc.keypoint_columns([0, 2])],
                               torch.cat([points["wrist"][:, [0, 2]].flatten(1), points["scene"][:, [0, 2]].flatten(1)], 1))
    assert not torch.allclose(feats[0, d:d + 4 * k], feats[1, d:d + 4 * k])  # two layouts, two sets of keypoints
    none = VisionLanguageEncoder(dataclasses.replace(DEBUG.encoder, keypoint_features=0), bank)
    assert none.feature_dim == d + DEBUG.encoder.language_dim


def test_five_prompts_give_distinct_features(bank):
    enc = VisionLanguageEncoder(DEBUG.encoder, bank)
    obs = observe("five-task", seed=0)
    feats = enc.encode([{**obs, "instruction": p} for p in FIVE])
    lang = feats[:, -DEBUG.encoder.language_dim:]
    # Same frames: only the language part may differ, and it must, for every pair,
    # including the mirrored stacking prompts that mean pooling nearly merges.
    assert np.allclose(feats[:, :-DEBUG.encoder.language_dim], feats[0, :-DEBUG.encoder.language_dim])
    dists = np.linalg.norm(lang[:, None] - lang[None], axis=-1)
    assert dists[np.triu_indices(5, 1)].min() > 0.05 * np.linalg.norm(lang, axis=1).mean()


def test_checkpoint_round_trips_bit_for_bit_and_mismatch_raises(vision_policy, tmp_path):
    d = vision_policy.save(tmp_path / "ckpt")
    loaded = Policy.load(d, task="plug-charger")
    for a, b in [(vision_policy.actor, loaded.actor), (vision_policy.encoder, loaded.encoder)]:
        sa, sb = a.state_dict(), b.state_dict()
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    obs = observe()
    z = np.ones((5, 5), np.float32)
    assert np.array_equal(vision_policy.act(obs, z), loaded.act(obs, z))
    assert not list(d.glob("*.pt")) and not list(d.glob("*.pkl"))

    with pytest.raises(ValueError, match="for task 'plug-charger', not 'stack-blocks'"):
        Policy.load(d, task="stack-blocks")
    meta = json.loads((d / "config.json").read_text())
    meta["policy"]["actor"]["hidden"] = 32
    (d / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"shape mismatch: .*cond\.1\.weight"):
        Policy.load(d)
    meta["policy"]["actor"]["hiden"] = 32
    (d / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="Did you mean 'hidden'"):
        Policy.load(d)


def test_sft_on_debug_config_beats_the_untrained_actor(tmp_path):
    record_demos("pick-banana", 3, seed=0, out=tmp_path / "demos", image_size=None, progress=False)
    p = preset("debug-state")
    policy = Policy.build("pick-banana", 10, p.policy, state_dim=TASKS["pick-banana"].state_dim)
    data = demo_dataset(read_demos(tmp_path / "demos"), policy)
    assert data.actions.shape == (len(data), 10, 5)
    sparse = demo_dataset(read_demos(tmp_path / "demos"), policy, stride=10)  # one per executed chunk, as replay
    lengths = np.bincount(read_demos(tmp_path / "demos").column("episode_id").to_numpy())
    assert len(sparse) == sum(-(-n // 10) for n in lengths if n)
    np.testing.assert_array_equal(sparse.actions[0], data.actions[0])
    np.testing.assert_array_equal(sparse.actions[1], data.actions[10])
    with pytest.raises(ValueError, match="chunk_stride must be a positive"):
        SFTConfig(chunk_stride=0)
    before = one_step_error(policy, data)
    losses = train_sft(policy, data, p.sft, progress=False)
    after = one_step_error(policy, data)
    assert after < 0.5 * before, (before, after)
    assert np.mean(losses[-20:]) < np.mean(losses[:20])
    result = evaluate(policy, "pick-banana", 2, progress=False)
    assert result.trials == 2 and len(result.episode_lengths) == 2
    assert "pick-banana" in result.table()


def test_evaluation_acts_on_one_torch_thread_and_restores_the_count():
    policy = Policy.build("pick-banana", 10, preset("debug-state").policy, state_dim=TASKS["pick-banana"].state_dim)
    seen, act = [], policy.act
    policy.act = lambda *a, **k: seen.append(torch.get_num_threads()) or act(*a, **k)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        evaluate(policy, "pick-banana", 1, progress=False)
        assert seen and set(seen) == {1}  # the CNN's sums in one order in every process (notebook §22.2)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)



def test_input_standardisation_has_a_floor_and_a_clip_shared_with_the_critic():
    """A feature nearly constant in the demos (the charger's tilt) must not reach actor or critic as a
    100-sigma input once online contact moves it (notebook §8): std floor at fit time, clip at run time."""
    from rapolicy_ray.policy.critic import Critic
    from rapolicy_ray.learner.learner import Learner
    from rapolicy_ray.config.train_config import train_preset

    policy = Policy.build("plug-charger", 5, preset("debug-state").policy, state_dim=10)
    actor, cfg = policy.actor, policy.actor.config
    g = torch.Generator().manual_seed(0)
    feats, prop = torch.randn(64, 10, generator=g), torch.randn(64, 11, generator=g)
    feats[:, 5] = 0.3 + 1e-5 * torch.randn(64, generator=g)  # nearly constant in the "demos"
    actor.set_normalization(feats, prop)
    assert actor.obs_std[5] == pytest.approx(cfg.input_std_floor)
    z = torch.zeros(1, 5, 5)
    far, farther = feats[:1].clone(), feats[:1].clone()
    far[0, 5] = 0.3 + 2 * cfg.input_clip * cfg.input_std_floor  # past the clip
    farther[0, 5] = 0.3 + 1000 * cfg.input_std_floor        # far beyond it: the same input to the network
    assert torch.equal(actor.sample(far, prop[:1], z), actor.sample(farther, prop[:1], z))
    near = feats[:1].clone()
    near[0, 5] = 0.3 + 0.5 * cfg.input_std_floor              # inside the range: the input still matters
    assert not torch.equal(actor.sample(near, prop[:1], z), actor.sample(far, prop[:1], z))

    learner = Learner(actor, 10, 11, train_preset("debug").learner)
    critic: Critic = learner.critic
    assert critic.input_clip == cfg.input_clip and torch.equal(critic.obs_std, actor.obs_std)
    assert torch.equal(critic.v(far, prop[:1]), critic.v(farther, prop[:1]))


def test_colour_jitter_keeps_the_image_and_changes_only_its_colours():
    from rapolicy_ray.workflows.pretrain import jitter

    img = observe(size=32)["scene_rgb"][None].repeat(4, 0)
    same = jitter(img, 0.0, np.random.default_rng(0))
    assert same.dtype == torch.uint8 and np.array_equal(same.numpy(), img)
    out = jitter(img, 0.1, np.random.default_rng(0)).numpy().astype(float)
    assert out.shape == img.shape and not np.array_equal(out[0], out[1])  # each image its own draw
    # Brightness and contrast only: each pixel's new value is one increasing function of its old value per image
    # (per channel too), so nothing moves in space and the order of intensities is kept.
    for k in range(4):
        x, y = img[k].reshape(-1).astype(float), out[k].reshape(-1)
        order = np.argsort(x, kind="stable")
        assert (np.diff(y[order]) >= 0).all()
        assert abs(np.corrcoef(x, y)[0, 1]) > 0.99


def test_the_corpus_renders_only_its_kept_frames_and_they_are_the_episodes_frames():
    """gather_corpus steps without rendering between kept frames: what it keeps must be the frames a fully
    rendered run of the same seeded expert shows (wipe-whiteboard: the marks are a texture that changes)."""
    import dataclasses

    from rapolicy_ray.experts import make_expert
    from rapolicy_ray.policy.config import PretrainConfig
    from rapolicy_ray.workflows.pretrain import gather_corpus

    task, index, stride = "wipe-whiteboard", 3, 7
    cfg = dataclasses.replace(PretrainConfig(), episodes_per_task=1, frame_stride=stride, noises=(0.3,))
    corpus = gather_corpus(task, cfg, 32, index)
    env = make_env(task, EnvConfig(image_size=32))
    expert, seed = make_expert(env, seed=cfg.seed + index), cfg.seed + 10_000 * index
    expert.noise = 0.3
    obs, info = env.reset(seed=seed, options={"prompt": 0})
    expert.reset(seed)
    frames, term, trunc = [], False, False
    while not (term or trunc):
        frames.append((obs["wrist_rgb"], obs["scene_rgb"], np.concatenate([info["privileged"], obs["proprio"]])))
        obs, _, term, trunc, info = env.step(expert.act())
    env.close()
    kept = frames[::stride]
    assert len(corpus.targets) == len(kept) > 3
    for k, (wrist, scene, target) in enumerate(kept):
        assert np.array_equal(corpus.wrist[k], wrist) and np.array_equal(corpus.scene[k], scene)
        assert np.allclose(corpus.targets[k], target)
    assert not np.array_equal(corpus.scene[0], corpus.scene[-1])


def test_the_corpus_keeps_the_frames_near_the_goal_at_their_own_stride():
    import dataclasses

    from rapolicy_ray.policy.config import PretrainConfig
    from rapolicy_ray.workflows.pretrain import gather_corpus, goal_distance

    base = dataclasses.replace(PretrainConfig(), episodes_per_task=2, frame_stride=50, noises=(0.0,))
    sparse = gather_corpus("plug-charger", base, 32, 0)
    dense = gather_corpus("plug-charger", dataclasses.replace(base, near_goal_m=0.01, near_goal_stride=1), 32, 0)
    assert len(dense.targets) > len(sparse.targets) + 5
    kept = {row.tobytes() for row in sparse.targets}
    added = [row for row in dense.targets if row.tobytes() not in kept]
    assert len(added) == len(dense.targets) - len(sparse.targets)  # the uniform stride's frames are all still there
    assert all(goal_distance("plug-charger", row) < 0.01 for row in added)


def test_pretraining_on_hand_frame_targets_regresses_them_beside_the_state(tmp_path):
    """PretrainConfig.hand_frame: each task's goal-relative positions in the hand's frame are regressed too, between
    the state and the proprio (which stays last: the heads read it); the encoder trains and saves."""
    import dataclasses

    from rapolicy_ray.policy.config import PretrainConfig, preset
    from rapolicy_ray.policy.state_features import hand_frame_positions
    from rapolicy_ray.workflows.pretrain import gather_corpus, load_pretrained_encoder, pretrain_encoder, with_hand_frame

    c = gather_corpus("five-task", dataclasses.replace(PretrainConfig(), episodes_per_task=1, frame_stride=10), 32, 4)
    h = with_hand_frame(c)
    state, proprio = c.targets[:, :-PROPRIO_DIM], c.targets[:, -PROPRIO_DIM:]
    rel = hand_frame_positions("five-task", state, proprio)
    assert rel.shape[1] == 6 and h.targets.shape[1] == c.targets.shape[1] + 6
    np.testing.assert_array_equal(h.targets[:, -PROPRIO_DIM:], proprio)
    np.testing.assert_allclose(h.targets[:, state.shape[1]:-PROPRIO_DIM], rel)
    debug = preset("debug")
    summary = pretrain_encoder(tmp_path / "enc", debug.policy.encoder,
                               dataclasses.replace(debug.pretrain, hand_frame=True, steps=20), progress=False,
                               log=lambda *_: None)
    assert summary["pretrain"]["hand_frame"] and np.isfinite(summary["state_mse_last"])
    assert load_pretrained_encoder(tmp_path / "enc").config == debug.policy.encoder


def test_a_keypoint_corpus_places_each_body_on_its_pixels_and_the_head_trains(tmp_path):
    """PretrainConfig.keypoint_weight: the corpus records where each task's keypoint bodies are in both cameras (the
    charger on white pixels, the socket on dark ones, where in view); a keypoint head trains on them."""
    import dataclasses

    from rapolicy_ray.policy.config import PretrainConfig
    from rapolicy_ray.workflows.pretrain import KEYPOINT_CHANNELS, gather_corpus, pretrain_encoder

    assert len(KEYPOINT_CHANNELS) == 9 and KEYPOINT_CHANNELS["charger"] != KEYPOINT_CHANNELS["socket"]
    cfg = dataclasses.replace(PretrainConfig(), episodes_per_task=1, frame_stride=3, keypoint_weight=0.01,
                              seed=300_000, noises=(0.0,))
    c = gather_corpus("plug-charger", cfg, 96, 0)
    assert gather_corpus("plug-charger", dataclasses.replace(cfg, keypoint_weight=0.0), 96, 0).keypoints is None
    for camera, images in (("scene", c.scene), ("wrist", c.wrist)):
        xy, seen = c.keypoints[camera]
        assert xy.shape == (len(c.targets), 2, 2) and seen[:, 0].all()  # the charger: always in both views
        col, row = np.floor((xy + 1) / 2 * 96).astype(int).transpose(2, 0, 1)
        first = 0  # the first frame: the charger in the hand, the socket uncovered
        assert images[first, row[first, 0], col[first, 0]].min() > 170
        if seen[first, 1]:
            assert images[first, row[first, 1], col[first, 1]].max() < 110
    assert c.keypoints["scene"][1][:, 1].all() and not c.keypoints["wrist"][1][:, 1].all()  # the wrist's view is narrow
    debug = preset("debug")
    summary = pretrain_encoder(tmp_path / "enc", debug.policy.encoder,
                               dataclasses.replace(debug.pretrain, keypoint_weight=0.01, steps=20), progress=False,
                               log=lambda *_: None)
    assert summary["keypoint_px2_last"] is not None and np.isfinite(summary["keypoint_px2_last"])
