"""Mirror augmentation (``train.mirror``): a clip seen left-right flipped is the same event, and the
environment keeps its frames, bottom-up maps and flow apart from the clip's own."""

import numpy as np
import pytest
import torch

from drivex.attention.saliency import build_saliency_model
from drivex.data.datasets import open_dataset
from drivex.data.preprocess import has_fixation
from drivex.env.cache import BottomUpCache, FrameCache
from drivex.env.dashcam import DashcamEnv
from drivex.env.observer import AttentionObserver
from drivex.synth import SynthConfig, generate

INPUT = (64, 160)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    root = tmp_path_factory.mktemp("mirror") / "b"
    generate(root, SynthConfig(clips=6, seed=4, seconds=3, width=264, height=110, fps=10), progress=False)
    clips = [c for split in ("training", "validation", "testing") for c in open_dataset(root, split, interval=2)]
    # an accident whose hazard is seen and whose gaze is recorded, off the frame's centre line
    return next(c for c in clips if c.label == 1 and any(b is not None for b in c.hazard_boxes())
                and has_fixation(c.fixations).any())


def test_a_mirrored_clip_is_the_clip_flipped_and_its_mirror_is_the_clip(clip):
    m = clip.mirror()
    assert m.mirrored and not clip.mirrored and m.clip_id == clip.clip_id and m.label == clip.label
    frames = np.stack([f.rgb for f in clip.frames()])
    assert not np.array_equal(frames, frames[:, :, ::-1])  # the scene is not symmetric
    np.testing.assert_array_equal(np.stack([f.rgb for f in m.frames()]), frames[:, :, ::-1])
    np.testing.assert_array_equal(m.attention_maps(), clip.attention_maps()[:, :, ::-1])
    width = clip.video_size[0]
    seen = has_fixation(clip.fixations)
    np.testing.assert_array_equal(has_fixation(m.fixations), seen)  # none stays none
    np.testing.assert_allclose(m.fixations[seen, 0], np.clip(width - clip.fixations[seen, 0], 1, width))
    np.testing.assert_array_equal(m.fixations[:, 1], clip.fixations[:, 1])
    for a, b in zip(clip.hazard_boxes(), m.hazard_boxes(), strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            assert b == pytest.approx((width - a[2], a[1], width - a[0], a[3]))
    back = m.mirror()
    assert not back.mirrored and back.hazard_boxes() == clip.hazard_boxes()
    np.testing.assert_allclose(back.fixations[seen], clip.fixations[seen])


def test_the_environment_sees_the_mirrored_frames_and_gaze_and_never_serves_the_clips_own(clip):
    torch.manual_seed(0)
    observer = AttentionObserver(build_saliency_model("lite", INPUT), INPUT, state="drivex")
    env = DashcamEnv([clip], observer, bottom_up_cache=BottomUpCache(), frame_cache=FrameCache())
    own = env._episode([clip])  # fills every cache with the clip's own frames first
    flipped = env._episode([clip.mirror()])
    fresh = DashcamEnv([clip], observer)._episode([clip.mirror()])  # no cache at all
    assert torch.equal(flipped.frames, fresh.frames)
    torch.testing.assert_close(flipped.flow, fresh.flow)
    torch.testing.assert_close(flipped.bottom_up.saliency, fresh.bottom_up.saliency, atol=2e-2, rtol=0)  # fp16 cache
    assert not torch.allclose(flipped.bottom_up.saliency, own.bottom_up.saliency, atol=2e-2)
    lb = clip.letterbox(INPUT)
    if lb.offset_x == INPUT[1] - lb.offset_x - lb.new_w:  # symmetric bars: the input is the flipped input
        assert torch.equal(flipped.frames, own.frames.flip(3))
    seen = own.fixations[0].abs().sum(1) > 0
    assert torch.equal(flipped.fixations[0].abs().sum(1) > 0, seen)
    torch.testing.assert_close(flipped.fixations[0, seen, 0], 1 - own.fixations[0, seen, 0], atol=2 / INPUT[1],
                               rtol=0)
    torch.testing.assert_close(flipped.fixations[0, :, 1], own.fixations[0, :, 1])
