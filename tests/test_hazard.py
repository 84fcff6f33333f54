"""The hazard detector (drivex.attention.hazard): G's backbone with a frame-difference stem, its targets,
learning a box, and its weight files."""

import numpy as np
import pytest
import torch

from drivex.attention.hazard import (
    HazardNet,
    detector_input,
    hazard_cells,
    load_hazard_net,
    map_peaks,
    points_in_boxes,
    previous_steps,
)
from drivex.attention.saliency import build_saliency_model, save_saliency_weights
from drivex.errors import WeightsError


def test_starts_from_g_and_sees_the_frame_as_g_does():
    torch.manual_seed(3)
    g = build_saliency_model("lite", (64, 96)).eval()
    net = HazardNet.from_saliency(g).eval()
    frame = torch.randn(2, 3, 64, 96)
    still = detector_input(frame, frame)  # no change since the previous step: the difference channels are 0
    assert still.shape == (2, 6, 64, 96)
    with torch.no_grad():
        assert torch.allclose(net.stem(still), g.stem(frame), atol=1e-5)
        moved = net.stem(detector_input(frame, frame.roll(4, dims=3)))
        assert not torch.allclose(moved, g.stem(frame), atol=1e-3)  # the difference channels are read
        assert net(still).shape == (2, 1, 8, 12)


def test_starting_from_g_is_seeded_and_leaves_the_global_generator_alone():
    g = build_saliency_model("lite", (64, 96))
    torch.manual_seed(5)
    expected = torch.rand(4)
    torch.manual_seed(5)
    first = HazardNet.from_saliency(g, seed=1)
    assert torch.equal(torch.rand(4), expected)
    again, other = HazardNet.from_saliency(g, seed=1), HazardNet.from_saliency(g, seed=2)
    assert all(torch.equal(a, b) for a, b in zip(first.state_dict().values(), again.state_dict().values(), strict=True))
    assert not torch.equal(first.head[0].weight, other.head[0].weight)


def test_a_stride_4_detector_marks_a_grid_twice_as_fine_and_its_files_say_so(tmp_path):
    g = build_saliency_model("lite", (64, 96)).eval()
    fine = HazardNet.from_saliency(g, stride=4).eval()
    with torch.no_grad():
        assert fine(torch.randn(2, 6, 64, 96)).shape == (2, 1, 16, 24) and fine.output_shape == (16, 24)
        assert torch.equal(fine.stem[0].weight[:, :3], g.stem[0].weight)  # the backbone starts as G's all the same
    path = tmp_path / "fine.pt"
    save_saliency_weights(fine, path, {"stride": 4})
    again = load_hazard_net(path)[0]
    x = torch.randn(1, 6, 64, 96)
    with torch.no_grad():
        assert again.stride == 4 and torch.equal(again(x), fine(x))
    with pytest.raises(ValueError, match="4 or 8"):
        HazardNet((64, 96), stride=2)


def test_refuses_a_g_other_than_lite():
    with pytest.raises(WeightsError, match="lite G"):
        HazardNet.from_saliency(torch.nn.Conv2d(3, 1, 1))


def test_targets_are_the_cells_inside_the_box_from_the_onset_on():
    boxes = np.array([[0.0, 0.0, 0.5, 1.0], [0.0, 0.0, 0.5, 1.0], [np.nan] * 4, [0.5, 0.5, 1.0, 1.0]])
    seen, inside = hazard_cells(boxes, np.array([False, True, True, True]), (4, 6))
    assert seen.tolist() == [False, True, False, True]
    assert not inside[0].any() and not inside[2].any()
    assert inside[1][:, :3].all() and not inside[1][:, 3:].any()
    assert inside[3].sum() == 2 * 3 and inside[3][2:, 3:].all()


def test_a_hazard_smaller_than_a_cell_still_marks_the_cell_it_is_in():
    # between the cell centres of a 4x6 grid: no centre lies inside it
    tiny = np.array([[0.36, 0.3, 0.4, 0.36]])
    seen, inside = hazard_cells(tiny, np.array([True]), (4, 6))
    assert seen.tolist() == [True]
    assert inside.sum() == 1 and inside[0, 1, 2]


def test_peaks_and_whether_they_are_inside_boxes():
    maps = torch.zeros(2, 1, 4, 8)
    maps[0, 0, 1, 6] = 1.0
    maps[1, 0, 3, 0] = 1.0
    peaks = map_peaks(maps)
    assert np.allclose(peaks, [[6.5 / 8, 1.5 / 4], [0.5 / 8, 3.5 / 4]])
    boxes = np.array([[0.75, 0.25, 1.0, 0.5], [0.5, 0.5, 1.0, 1.0]])
    assert points_in_boxes(peaks, boxes).tolist() == [True, False]
    frames = torch.arange(3.0).view(3, 1)
    assert previous_steps(frames).view(-1).tolist() == [0.0, 0.0, 1.0]


@pytest.fixture
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny convolutions: more threads only contend
    yield
    torch.set_num_threads(threads)


def test_learns_where_a_moving_square_is(one_thread):
    """A bright square that moves, beside a still one: trained on the moving one's cells, the peak lands on it."""
    torch.manual_seed(0)
    net = HazardNet.from_saliency(build_saliency_model("lite", (64, 96)))
    frames = torch.zeros(4, 3, 64, 96)
    previous = torch.zeros_like(frames)
    target = torch.zeros(4, 1, 8, 12)
    for k in range(4):
        x = 8 + 16 * k
        frames[k, :, 40:56, x:x + 16] = 1.0  # the mover
        previous[k, :, 40:56, x - 4:x + 12] = 1.0
        frames[k, :, 8:24, 72:88] = previous[k, :, 8:24, 72:88] = 1.0  # still, equally bright
        target[k, 0, 5:7, x // 8:(x + 16) // 8] = 1.0
    opt = torch.optim.Adam(net.parameters(), 3e-3)
    x = detector_input(frames, previous)
    for _ in range(40):
        loss = torch.nn.functional.binary_cross_entropy_with_logits(net(x), target, pos_weight=torch.tensor(10.0))
        opt.zero_grad()
        loss.backward()
        opt.step()
    net.eval()
    with torch.no_grad():
        peaks = map_peaks(net(x))
    boxes = np.array([[(8 + 16 * k) / 96, 40 / 64, (24 + 16 * k) / 96, 56 / 64] for k in range(4)])
    assert points_in_boxes(peaks, boxes).all()


def test_weight_files_round_trip_and_refuse_g(tmp_path):
    net = HazardNet((64, 96)).eval()
    path = tmp_path / "hazard.pt"
    save_saliency_weights(net, path, {"epoch": 2})
    again, meta = load_hazard_net(path)
    assert meta["epoch"] == 2 and again.input_shape == (64, 96)
    x = torch.randn(1, 6, 64, 96)
    with torch.no_grad():
        assert torch.equal(again(x), net(x))
    g_path = tmp_path / "saliency.pt"
    save_saliency_weights(build_saliency_model("lite"), g_path)
    with pytest.raises(WeightsError, match="not a hazard detector"):
        load_hazard_net(g_path)


def test_centre_targets_peak_at_the_box_centre():
    from drivex.training.hazard import HazardTrainConfig, centre_heat

    heat = centre_heat(np.array([0.5, 0.25, 1.0, 0.75]), (8, 12))
    assert heat.shape == (8, 12) and heat.max() == 1.0
    y, x = np.unravel_index(heat.argmax(), heat.shape)
    assert (x, y) in {(8, 3), (8, 4), (9, 3), (9, 4)}  # the cells round the centre (0.75, 0.5)
    assert heat[:, :3].max() < 1e-3  # far outside the box it is nearly 0
    tiny = centre_heat(np.array([0.1, 0.1, 0.1, 0.1]), (8, 12))  # smaller than a cell: still a 1 somewhere
    assert tiny.max() == 1.0 and tiny[0, 1] == 1.0
    with pytest.raises(ValueError, match="target"):
        HazardTrainConfig(target="corner")
