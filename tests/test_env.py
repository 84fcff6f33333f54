import numpy as np
import pytest
import torch
from dada_fixture import make_dada

from drivex.attention.saliency import build_saliency_model
from drivex.attention.state import attention_state
from drivex.data.dada import DadaDataset
from drivex.env.cache import BottomUpCache, FrameCache
from drivex.env.dashcam import DashcamEnv, EnvConfig
from drivex.env.observer import AttentionObserver

INPUT = (96, 160)


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    lines = {"training": ["1/001 1 0 29 20", "2/003 0 0 19 -1", "1/004 1 3 28 10"]}
    root = make_dada(tmp_path_factory.mktemp("env") / "d", lines, n_frames=30, size_wh=(132, 55))
    return list(DadaDataset(root, "training", interval=5))


@pytest.fixture(scope="module")
def observer():
    torch.manual_seed(0)
    return AttentionObserver(build_saliency_model("lite", INPUT), INPUT)


def run_episode(env, clips, seed=0):
    torch.manual_seed(seed)
    state, info = env.reset(options={"clips": clips})
    states, rewards, infos, dones = [state], [], [info], []
    done = torch.zeros(len(clips), dtype=torch.bool)
    while not done.all():
        state, reward, terminated, truncated, info = env.step(torch.rand(len(clips), 3) * 2 - 1)
        done |= terminated
        states.append(state), rewards.append(reward), infos.append(info), dones.append(terminated)
    return states, rewards, infos, dones


def test_reset_and_step_shapes(clips, observer):
    env = DashcamEnv(clips, observer, EnvConfig(batch_size=2))
    state, info = env.reset(seed=1)
    assert state.shape == (2, 128) and info["fused"].shape == (2, 1, 12, 20)
    assert torch.equal(info["top_down"], info["bottom_up"]) and info["fusion_weight"].eq(0).all()
    out = env.step(torch.zeros(2, 3))
    assert len(out) == 5
    s, r, term, trunc, info = out
    assert s.shape == (2, 128) and r.shape == (2,) and term.dtype == torch.bool and not trunc.any()
    for key in ("score", "fixation_xy", "time_s", "toa_s", "committed_s", "is_accident", "next_fixation_norm",
                "fusion_weight"):
        assert key in info
    assert info["committed_s"].tolist() == [0.0, 0.0]  # DADA-2000 does not say when an accident is committed
    assert info["score"].tolist() == [0.5, 0.5]
    # action (0, 0) looks at the centre of the unpadded image
    assert info["fixation_xy"][0].tolist() == pytest.approx([80.0, 48.0], abs=1.0)
    # dynamic fusion: weight min(0.5, score 0.5)
    assert info["fusion_weight"].tolist() == pytest.approx([0.5, 0.5])


def test_first_state_is_the_bottom_up_state(clips, observer):
    env = DashcamEnv(clips, observer)
    state, info = env.reset(options={"clips": clips[:1]})
    frames = env.normalise(env.episode.frames[:, 0])
    bu = observer.bottom_up(frames)
    torch.testing.assert_close(state, attention_state(bu.saliency, bu.volume))


def test_episode_lengths_last_step_and_variable_length_batches(clips, observer):
    env = DashcamEnv(clips, observer)
    states, rewards, infos, dones = run_episode(env, clips)
    lengths = [c.num_steps for c in clips]             # 6, 4, 6 steps
    assert lengths == [6, 4, 6] and len(rewards) == max(lengths)
    done_at = [int(torch.stack(dones)[:, b].float().argmax()) for b in range(3)]
    assert done_at == [n - 1 for n in lengths]
    for b, n in enumerate(lengths):
        assert rewards[n - 1][b] == 0                  # last step: zero reward ...
        assert torch.equal(states[n][b], states[n - 1][b])   # ... and the same state again
        for t in range(n, len(rewards)):
            assert rewards[t][b] == 0 and not infos[t + 1]["active"][b]


def test_change_state_is_centred_on_each_clips_own_past(clips, observer):
    """``drivex+change``: the environment carries each clip's running mean, a clip of its own in a batch of
    clips of other lengths."""
    changing = AttentionObserver(observer.model, INPUT, state="drivex+change")
    states = torch.stack(run_episode(DashcamEnv(clips, changing), clips)[0])  # (T + 1, B, 226)
    layout = changing.state_spec.slices()
    base = torch.cat([states[..., layout["where"]], states[..., layout["motion"]]], dim=-1)
    change = states[..., layout["change"]]
    for b, n in enumerate(c.num_steps for c in clips):
        assert torch.equal(change[0, b], torch.zeros(47))
        for t in range(1, n):
            torch.testing.assert_close(change[t, b], base[t, b] - base[:t, b].mean(0), atol=1e-5, rtol=1e-5)


def test_past_state_compares_each_clip_with_its_own_previous_steps(clips, observer):
    """``drivex+change+past``: both histories travel with each clip through a batch of clips of other lengths."""
    stacked = AttentionObserver(observer.model, INPUT, state="drivex+change+past")
    states = torch.stack(run_episode(DashcamEnv(clips, stacked), clips)[0])
    layout = stacked.state_spec.slices()
    base = torch.cat([states[..., layout["where"]], states[..., layout["motion"]]], dim=-1)
    past = states[..., layout["past"]].unflatten(-1, (3, 47))
    for b, n in enumerate(c.num_steps for c in clips):
        for t in range(n):
            for lag in (1, 2, 3):
                want = base[t, b] - base[t - lag, b] if t >= lag else torch.zeros(47)
                torch.testing.assert_close(past[t, b, lag - 1], want, atol=1e-5, rtol=1e-5)
            if t:
                change = states[t, b, layout["change"]]
                torch.testing.assert_close(change, base[t, b] - base[:t, b].mean(0), atol=1e-5, rtol=1e-5)


def test_rewards_follow_labels(clips, observer):
    env = DashcamEnv(clips, observer)
    env.reset(options={"clips": clips})
    # Score 1 everywhere: the accident clips earn the earliness weight at step 0 (= 1), the other 0.
    _, reward, *_ , info = env.step(torch.tensor([[1.0, 0, 0]] * 3))
    assert info["reward_anticipation"].tolist() == pytest.approx([1.0, 0.0, 1.0])


def test_cache_hits_give_identical_observations_and_never_stale(clips, observer, tmp_path):
    cache = BottomUpCache(disk_dir=tmp_path / "cache")
    env = DashcamEnv(clips, observer, bottom_up_cache=cache, frame_cache=FrameCache())
    first = run_episode(env, clips, seed=3)[0]
    misses = cache.memory.misses
    second = run_episode(env, clips, seed=3)[0]
    assert cache.memory.misses == misses and cache.memory.hits > 0
    for a, b in zip(first, second, strict=True):
        assert torch.equal(a, b)
    assert len(list((tmp_path / "cache").rglob("*.npy"))) == sum(c.num_steps for c in clips)
    # A fresh cache reading the disk copy serves the same values.
    env_disk = DashcamEnv(clips, observer, bottom_up_cache=BottomUpCache(disk_dir=tmp_path / "cache"))
    for a, b in zip(first, run_episode(env_disk, clips, seed=3)[0], strict=True):
        assert torch.equal(a, b)
    # Change the model: the cache must recompute, not serve the old maps.
    changed = AttentionObserver(build_saliency_model("lite", INPUT), INPUT)
    with torch.no_grad():
        for p in changed.model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    env2 = DashcamEnv(clips, changed, bottom_up_cache=cache)
    fresh = DashcamEnv(clips, changed)
    a, b = run_episode(env2, clips, seed=3)[0], run_episode(fresh, clips, seed=3)[0]
    assert not torch.equal(a[0], first[0])
    np.testing.assert_allclose(a[0].numpy(), b[0].numpy(), atol=2e-2)   # fp16 storage vs fp32


def test_cache_keeps_reduced_precision_apart(clips, observer):
    cache = BottomUpCache()
    DashcamEnv(clips, observer, bottom_up_cache=cache).reset(options={"clips": clips[:1]})
    fp32_key = cache.model_key
    torch.manual_seed(0)  # the same weights as `observer`, run in bf16
    bf16 = AttentionObserver(build_saliency_model("lite", INPUT), INPUT, precision="bf16")
    DashcamEnv(clips, bf16, bottom_up_cache=cache).reset(options={"clips": clips[:1]})
    assert cache.model_key != fp32_key and "bf16" in cache.model_key and "bf16" not in fp32_key


def test_optical_flow_stays_within_the_cache_budget_and_recomputes_the_same(clips):
    torch.manual_seed(0)
    motion = AttentionObserver(build_saliency_model("lite", INPUT), INPUT, state="drivex")
    roomy = DashcamEnv(clips, motion, bottom_up_cache=BottomUpCache())  # both round bottom-up to fp16
    one_clip = roomy._flow(clips[0], roomy._load_frames(clips[0]))
    budget = int(1.5 * one_clip.numel() * 2)  # room for one clip's fp16 flow, not two
    tight = DashcamEnv(clips, motion, bottom_up_cache=BottomUpCache(max_bytes=budget))
    first = run_episode(roomy, clips)[0]
    second = run_episode(tight, clips)[0]
    assert tight._flows.bytes <= budget and len(tight._flows._items) == 1
    for a, b in zip(first, second, strict=True):
        torch.testing.assert_close(a, b)
    again = run_episode(tight, clips)[0]  # evicted flows are recomputed identically
    for a, b in zip(first, again, strict=True):
        torch.testing.assert_close(a, b)
