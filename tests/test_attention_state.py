"""drivex's observation beside DRIVE's: the named parts, their meaning on analytic inputs, optical flow."""

import math

import cv2
import numpy as np
import pytest
import torch
from conftest import SHARED_REAL

from drivex.attention.motion import (
    FLOW_WIDTH,
    divergence,
    flow_maps,
    grey_small,
    input_to_uint8,
    optical_flow,
    picture_span,
    sequence_flow,
)
from drivex.attention.state import (
    COURSE_MISS,
    DRIVEX_PARTS,
    GLANCE_RADII,
    StateInputs,
    StateSpec,
    attention_state,
    course_map,
    state_dim,
)
from drivex.env.observer import model_input


def inputs(b=2, h=12, w=16, seed=0, **kw):
    g = torch.Generator().manual_seed(seed)
    return StateInputs(torch.rand(b, 1, h, w, generator=g), torch.randn(b, 64, h, w, generator=g), **kw)


def test_drive_state_is_drives_exactly():
    inp = inputs()
    assert torch.equal(StateSpec("drive")(inp), attention_state(inp.saliency, inp.volume))
    assert state_dim() == StateSpec("drive").dim() == 128


def test_drivex_parts_dims_and_names():
    spec = StateSpec("drivex")
    assert spec.parts == DRIVEX_PARTS and spec.needs_motion
    assert spec(inputs()).shape == (2, spec.dim()) == (2, 128 + 16 + 31 + 4)
    # parts may be named in any order; they are laid out in the canonical one
    assert StateSpec("gaze+pooled").parts == ("pooled", "gaze") and not StateSpec("gaze+pooled").needs_motion
    for name in ("pooled+where", "where+motion+gaze", "motion"):
        spec = StateSpec(name)
        assert spec(inputs()).shape == (2, spec.dim())
    layout = StateSpec("drivex").slices()
    assert [(p, sl.start, sl.stop) for p, sl in layout.items()] == [
        ("pooled", 0, 128), ("where", 128, 144), ("motion", 144, 175), ("gaze", 175, 179)]
    with pytest.raises(ValueError, match="unknown state 'pooled\\+colour'"):
        StateSpec("pooled+colour")


def test_glance_is_named_apart_from_drivex():
    spec = StateSpec("drivex+glance")
    assert spec.parts == (*DRIVEX_PARTS, "glance") and spec.dim() == StateSpec("drivex").dim() + 6
    assert StateSpec("glance+drive").parts == ("pooled", "glance") and StateSpec("glance+drive").needs_motion
    # the drivex state (and so every run made with it) keeps its size
    assert StateSpec("drivex").dim() == 179 and "glance" not in StateSpec("drivex").parts
    assert spec.slices()["glance"] == slice(179, 185)


def test_change_is_named_apart_and_carries_a_running_history():
    spec = StateSpec("drivex+change")
    assert spec.parts == (*DRIVEX_PARTS, "change") and spec.dim() == 179 + 47 and spec.needs_motion
    assert spec.slices()["change"] == slice(179, 226) and spec.history_dim == 48
    assert StateSpec("change").needs_motion and StateSpec("drivex").history_dim == 0
    assert StateSpec("drivex").step(inputs())[1].shape == (2, 0)


def test_change_is_each_step_less_the_mean_of_the_clips_earlier_steps():
    spec, base = StateSpec("change"), StateSpec("where+motion")
    steps = [inputs(seed=k, flow=torch.randn(2, 2, 12, 16, generator=torch.Generator().manual_seed(10 + k)) * 0.05)
             for k in range(4)]
    history, outs = None, []
    for inp in steps:
        inp = StateInputs(inp.saliency, inp.volume, inp.flow, history=history)
        state, history = spec.step(inp)
        outs.append(state)
        torch.testing.assert_close(state, spec(inp))
    assert torch.equal(outs[0], torch.zeros(2, 47))  # nothing changed yet at a clip's first step
    parts = torch.stack([base(inp) for inp in steps])  # (T, B, 47)
    for t in range(1, 4):
        torch.testing.assert_close(outs[t], parts[t] - parts[:t].mean(0), atol=1e-5, rtol=1e-5)
    assert history[:, -1].tolist() == [4.0, 4.0]
    torch.testing.assert_close(history[:, :-1], parts.sum(0))
    # a constant clip has no change at all
    same = StateInputs(steps[0].saliency, steps[0].volume, steps[0].flow, history=spec.step(steps[0])[1])
    assert spec(same).abs().max() < 1e-5


def test_past_is_each_step_less_each_of_the_previous_three():
    spec, base = StateSpec("drivex+past"), StateSpec("where+motion")
    assert spec.parts == (*DRIVEX_PARTS, "past") and spec.dim() == 179 + 3 * 47 and spec.history_dim == 3 * 48
    assert StateSpec("past").needs_motion and StateSpec("change+past").history_dim == 48 + 3 * 48
    steps = [inputs(seed=k, flow=torch.randn(2, 2, 12, 16, generator=torch.Generator().manual_seed(20 + k)) * 0.05)
             for k in range(5)]
    parts = torch.stack([base(inp) for inp in steps])  # (T, B, 47)
    history = None
    for t, inp in enumerate(steps):
        state, history = spec.step(StateInputs(inp.saliency, inp.volume, inp.flow, history=history))
        past = state[:, spec.slices()["past"]].view(2, 3, 47)
        for lag in (1, 2, 3):
            want = parts[t] - parts[t - lag] if t >= lag else torch.zeros(2, 47)  # nothing before the clip began
            torch.testing.assert_close(past[:, lag - 1], want, atol=1e-5, rtol=1e-5)


def test_change_and_past_keep_their_own_histories():
    both, change, past = StateSpec("change+past"), StateSpec("change"), StateSpec("past")
    steps = [inputs(seed=k, flow=torch.randn(2, 2, 12, 16, generator=torch.Generator().manual_seed(30 + k)) * 0.05)
             for k in range(4)]
    h_both = h_change = h_past = None
    for inp in steps:
        s_both, h_both = both.step(StateInputs(inp.saliency, inp.volume, inp.flow, history=h_both))
        s_change, h_change = change.step(StateInputs(inp.saliency, inp.volume, inp.flow, history=h_change))
        s_past, h_past = past.step(StateInputs(inp.saliency, inp.volume, inp.flow, history=h_past))
        torch.testing.assert_close(s_both, torch.cat([s_change, s_past], dim=1))
        torch.testing.assert_close(h_both, torch.cat([h_change, h_past], dim=1))


def _blob_flow(h, w, cx, cy, k=0.1, radius=4):
    """Flow (1, 2, h, w) in widths per step: a patch of cells round (cx, cy) expands by k per step."""
    xs = ((torch.arange(w) + 0.5) / w).view(1, w).expand(h, w)
    ys = ((torch.arange(h) + 0.5) / w).view(h, 1).expand(h, w)
    x0, y0 = (cx + 0.5) / w, (cy + 0.5) / w
    inside = ((torch.arange(w).view(1, w) - cx).abs() <= radius) & ((torch.arange(h).view(h, 1) - cy).abs() <= radius)
    return torch.stack([k * (xs - x0), k * (ys - y0)])[None] * inside


def test_glance_reads_the_motion_where_the_agent_looks():
    h, w = 30, 40
    assert round(GLANCE_RADII[0] * w) == 2  # the small window spans the blob below
    flow = _blob_flow(h, w, cx=30, cy=20, radius=4)
    flat = torch.ones(1, 1, h, w)

    def at(x, y):
        inputs = StateInputs(flat, torch.zeros(1, 64, h, w), flow, fixation=torch.tensor([[x, y]]))
        return StateSpec("glance")(inputs)[0].tolist()

    on = at((30 + 0.5) / w, (20 + 0.5) / h)
    off = at(0.1, 0.1)
    # the small window lies inside the looming blob (divergence 2k), the large one takes in its edges
    assert on[0] == pytest.approx(0.2, rel=0.05) and on[0] > on[1] > 0.0
    assert on[2] == pytest.approx(on[0] - divergence(flow).mean().item(), abs=1e-6)
    assert max(map(abs, off[:3])) < 1e-6  # nothing looms there (and the blob's divergence sums to ~0 over the frame)
    # a patch that slides right against a still scene: its flow relative to the frame's is to the right
    slide = torch.zeros(1, 2, h, w)
    slide[0, 0, 18:23, 28:33] = 0.02
    moved = StateSpec("glance")(StateInputs(flat, torch.zeros(1, 64, h, w), slide,
                                            fixation=torch.tensor([[30.5 / w, 20.5 / h]])))[0].tolist()
    assert moved[3] > 0.1 and moved[4] == pytest.approx(0.0, abs=1e-6)


def test_course_is_named_apart_from_drivex():
    spec = StateSpec("drivex+course")
    assert spec.parts == (*DRIVEX_PARTS, "course") and spec.needs_motion
    assert spec.dim() == StateSpec("drivex").dim() + 17 == 196 and spec.slices()["course"] == slice(179, 196)
    assert StateSpec("drivex+glance+course").parts[-2:] == ("glance", "course")
    assert spec(inputs()).shape == (2, 196)


def test_course_keeps_what_looms_at_a_constant_bearing():
    h, w = 30, 40
    still = _blob_flow(h, w, cx=28, cy=15, radius=5)  # expands by 10 % per step, its centre does not move
    c = course_map(still)[0, 0]
    peak = divmod(int(c.argmax()), w)
    assert abs(peak[0] - 15) <= 1 and abs(peak[1] - 28) <= 1
    assert c[15, 28].item() == pytest.approx(0.2, rel=0.1)  # the blob's divergence, 2 x 0.1, kept whole
    # the same blob sliding sideways by 0.03 widths a step (it heads 0.3 widths wide of the camera): gated out
    # (all but its trailing edge, where the flow jumps from the blob's to the still background's)
    blob = torch.zeros(h, w, dtype=torch.bool)
    blob[10:21, 23:34] = True
    sliding = still.clone()
    sliding[0, 0] += 0.03 * blob
    inner = torch.zeros(h, w, dtype=torch.bool)
    inner[12:19, 26:32] = True  # the blob less its edges (a window wide: the jump in flow there reads as expansion)
    assert course_map(sliding)[0, 0, inner].max().item() < 0.05 * c.max().item()
    # contracting (moving away) is not looming
    assert course_map(-still)[0, 0, 13:18, 26:31].max().item() == 0.0
    assert course_map(torch.zeros(1, 2, h, w)).abs().max().item() == 0.0


def test_course_gates_scenery_by_its_distance_from_the_focus_of_expansion():
    h, w = 30, 40
    xs = ((torch.arange(w) + 0.5) / w - 0.5).view(1, w).expand(h, w)
    ys = ((torch.arange(h) + 0.5) / w - 0.3).view(h, 1).expand(h, w)
    scene = torch.stack([0.1 * xs, 0.1 * ys])[None]  # the camera moves towards (0.5, 0.3 widths), 10 % a step
    c = course_map(scene)[0, 0]
    far = (xs ** 2 + ys ** 2).sqrt() > 2.5 * COURSE_MISS
    assert c[far].max().item() < 0.01 * 0.2 and c[(xs ** 2 + ys ** 2).sqrt() < 0.02].min().item() > 0.15
    part = StateSpec("course")(StateInputs(torch.ones(1, 1, h, w), torch.zeros(1, 64, h, w), scene))[0]
    assert part[14].item() == pytest.approx(0.0, abs=0.05)  # its mass is round the focus of expansion (x = 0)
    still = StateSpec("course")(StateInputs(torch.ones(1, 1, h, w), torch.zeros(1, 64, h, w)))[0]
    assert still.abs().max().item() == 0.0  # no flow (the first step): nothing looms


def test_glance_without_fixation_or_flow_looks_at_the_centre():
    h, w = 30, 40
    s = torch.full((1, 1, h, w), 0.1)
    s[0, 0, 14:17, 19:22] = 1.0  # salient at the centre
    out = StateSpec("glance")(StateInputs(s, torch.zeros(1, 64, h, w)))[0].tolist()
    assert out[:5] == [0.0] * 5
    assert out[5] > 1.0  # the centre window is much more salient than the map on average
    uniform = StateSpec("glance")(StateInputs(torch.ones(1, 1, h, w), torch.zeros(1, 64, h, w)))[0]
    assert uniform[5].item() == pytest.approx(0.0, abs=1e-6)


def test_where_finds_the_saliency_mass():
    s = torch.zeros(1, 1, 12, 16)
    s[0, 0, 1, 15] = 1.0  # top right corner cell
    out = StateSpec("where")(StateInputs(s, torch.zeros(1, 64, 12, 16)))[0]
    mx, my, sx, sy = out[:4].tolist()
    assert mx == pytest.approx(1.0) and my == pytest.approx(-1 + 2 / 11) and sx == sy == pytest.approx(0, abs=1e-3)
    share = out[4:].view(3, 4)
    assert share[0, 3] == pytest.approx(12.0) and share.sum() == pytest.approx(12.0)
    uniform = StateSpec("where")(StateInputs(torch.ones(1, 1, 12, 16), torch.zeros(1, 64, 12, 16)))[0]
    assert uniform[:2].tolist() == pytest.approx([0, 0], abs=1e-6) and uniform[4:].tolist() == pytest.approx([1] * 12)


def test_gaze_part():
    none = StateSpec("gaze")(inputs())
    assert none.tolist() == [[0, 0, 0, 0]] * 2
    seen = StateSpec("gaze")(inputs(fixation=torch.tensor([[0.5, 0.25], [1.0, 0.0]]),
                                    prev_score=torch.tensor([0.2, 0.9])))
    torch.testing.assert_close(seen, torch.tensor([[0, -0.5, 1, 0.2], [1, -1, 1, 0.9]]))


def test_divergence_of_a_radial_flow():
    h, w = 12, 16
    # cell centres, in widths (a cell of the map is 1/w of the width wide and high)
    xs = ((torch.arange(w) + 0.5) / w - 0.5).view(1, w).expand(h, w)
    ys = ((torch.arange(h) + 0.5) / w - 0.5 * h / w).view(h, 1).expand(h, w)
    k = 0.1  # every point moves away from the centre by 10 % of its offset: area grows by 1.1^2
    flow = torch.stack([k * xs, k * ys])[None]
    assert divergence(flow)[0, 0].mean().item() == pytest.approx(2 * k, rel=0.05)
    shift = torch.zeros(1, 2, h, w)
    shift[:, 0] = 0.05
    assert divergence(shift).abs().max().item() == 0.0


def textured(h=96, w=128, seed=0):
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 2.0)
    noise = (noise - noise.min()) / (noise.max() - noise.min())
    return np.repeat((noise * 255).astype(np.uint8)[..., None], 3, axis=2)


def test_optical_flow_measures_a_shift_in_widths_per_step():
    frame = textured()
    shifted = np.roll(frame, 6, axis=1)  # 6 px right of 128 = 0.047 widths
    flow = flow_maps(frame[None], shifted[None], (12, 16))
    inner = flow[0, :, 3:-3, 3:-3]
    assert inner[0].median().item() == pytest.approx(6 / 128, rel=0.15)
    assert abs(inner[1].median().item()) < 0.005
    assert flow_maps(None, frame[None], (12, 16)).abs().max().item() == 0.0


def test_optical_flow_sees_an_object_loom():
    frame = textured(seed=1)
    h, w = frame.shape[:2]
    zoom = cv2.resize(frame, None, fx=1.15, fy=1.15)
    y0, x0 = (zoom.shape[0] - h) // 2, (zoom.shape[1] - w) // 2
    closer = np.ascontiguousarray(zoom[y0:y0 + h, x0:x0 + w])
    div = divergence(flow_maps(frame[None], closer[None], (12, 16)))[0, 0, 3:-3, 3:-3]
    assert div.mean().item() == pytest.approx(1.15 ** 2 - 1, rel=0.35)
    away = divergence(flow_maps(closer[None], frame[None], (12, 16)))[0, 0, 3:-3, 3:-3]
    assert away.mean().item() < -0.1


def letterboxed(picture, bar=12):
    """``picture`` (h, w, 3) with black bars of ``bar`` rows above and below."""
    out = np.zeros((picture.shape[0] + 2 * bar, *picture.shape[1:]), np.uint8)
    out[bar:bar + picture.shape[0]] = picture
    return out


def test_flow_tracks_the_picture_inside_the_letterbox_and_leaves_the_bars_still():
    pic = textured(h=72, w=128, seed=3)
    a, b = letterboxed(pic), letterboxed(np.roll(pic, 4, axis=1))  # the picture moves 4 px right
    ga, gb = grey_small(a[None])[0], grey_small(b[None])[0]
    y0, y1, x0, x1 = picture_span(ga, gb)
    assert (x0, x1) == (0, FLOW_WIDTH) and 8 <= y0 <= 9 and 63 <= y1 <= 64  # the bars are 9 of 72 rows each
    flow = flow_maps(a[None], b[None], (12, 16), picture=True)[0]
    assert flow[:, 0].abs().max().item() == 0.0 and flow[:, -1].abs().max().item() == 0.0  # bar rows: still
    assert flow[0, 3:9, 3:-3].median().item() == pytest.approx(4 / 128, rel=0.2)
    # the picture's flow is Farneback on the picture alone; the default is the whole frame's (flow: frame)
    crop = optical_flow(np.ascontiguousarray(ga[y0:y1]), np.ascontiguousarray(gb[y0:y1]), (y1 - y0, FLOW_WIDTH),
                        picture=False)
    full = optical_flow(ga, gb, ga.shape, picture=True)
    np.testing.assert_allclose(full[:, y0:y1] * FLOW_WIDTH, crop * FLOW_WIDTH, atol=1e-4)
    assert not np.allclose(flow_maps(a[None], b[None], (12, 16))[0].numpy(), flow.numpy())
    black = np.zeros_like(a)
    assert picture_span(grey_small(black[None])[0], grey_small(black[None])[0]) is None
    assert flow_maps(black[None], black[None], (12, 16), picture=True).abs().max().item() == 0.0


@pytest.mark.skipif(not SHARED_REAL.is_dir(), reason="../shared/data/real is not beside the repository")
def test_flow_on_letterboxed_real_footage_does_not_diverge():
    from drivex.data.preprocess import Letterbox
    from drivex.io.video import VideoReader

    path = SHARED_REAL / "highway_test_small1_header_91_decodes_88.mp4"
    with pytest.warns(Warning):
        raw = [f.rgb for f in VideoReader(path, interval=4, partial_ok=True)]
    lb = Letterbox(*raw[0].shape[:2], 240, 320)
    frames = np.stack([lb.pad_image(f) for f in raw])
    widest = {mode: max(float(np.linalg.norm(optical_flow(a, b, a.shape, mode), axis=0).max()) * FLOW_WIDTH
                        for a, b in zip(grey_small(frames[:-1]), grey_small(frames[1:]), strict=True))
              for mode in (True, False)}
    # over the bars' edge Farneback diverges (hundreds of pixels in a 96-pixel frame); on the picture it tracks
    assert widest[True] < 30.0 and widest[False] > 100.0


def test_sequence_flow_equals_pairwise_and_the_standardised_path_is_exact():
    frames = np.stack([np.roll(textured(seed=2), k, axis=1) for k in range(0, 12, 4)])
    seq = sequence_flow(frames, (12, 16))
    assert seq[0].abs().max() == 0
    for t in (1, 2):
        torch.testing.assert_close(seq[t], flow_maps(frames[t - 1:t], frames[t:t + 1], (12, 16))[0])
    assert np.array_equal(input_to_uint8(model_input(frames)), frames)
    assert grey_small(frames).shape == (3, 72, FLOW_WIDTH)


def test_motion_part_reads_salient_looming():
    flow = torch.zeros(1, 2, 12, 16)
    xs = ((torch.arange(16) + 0.5) / 16).view(1, 16).expand(12, 16)
    flow[0, 0, :, 8:] = 0.1 * (xs[:, 8:] - xs[:, 8:].mean())  # the right half expands horizontally
    s = torch.zeros(1, 1, 12, 16)
    s[..., 8:] = 1.0
    out = StateSpec("motion")(StateInputs(s, torch.zeros(1, 64, 12, 16), flow=flow))[0]
    grid_div = out[:12].view(3, 4)
    assert grid_div[:, 2:].mean() > 0.05 and grid_div[:, :1].abs().max() < 1e-6
    salient_div, where_x, mass = out[24], out[28], out[30]
    assert salient_div > 0.05 and where_x > 0.3 and mass > 0 and math.isfinite(float(out.sum()))
    still = StateSpec("motion")(StateInputs(s, torch.zeros(1, 64, 12, 16)))[0]
    assert still.abs().max() == 0.0
