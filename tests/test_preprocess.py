import numpy as np
import pytest

from drivex.data.preprocess import Letterbox, denormalise, has_fixation, normalise, prepare_frame

DRIVE_INPUT = Letterbox(330, 792, 480, 640)


def test_padding_matches_drive(drive_compat):
    p = drive_compat["padding"]
    image = np.random.default_rng(p["image_seed"]).integers(0, 256, (330, 792, 3), dtype=np.uint8)
    padded = DRIVE_INPUT.pad_image(image)
    assert padded.shape == (480, 640, 3)
    rows = np.flatnonzero(padded.reshape(480, -1).any(axis=1))
    assert [rows[0], rows[-1]] == p["nonzero_rows_first_last"]
    assert padded.reshape(-1, 3).sum(axis=0).tolist() == p["padded_sum_per_channel"]


def test_points_into_input_match_drive(drive_compat):
    p = drive_compat["padding"]
    assert DRIVE_INPUT.to_input(np.array(p["points_xy"])).tolist() == p["padded_points_xy"]


def test_scales_to_point_match_drive(drive_compat):
    s = drive_compat["scales_to_point"]
    got = DRIVE_INPUT.action_to_point(np.array(s["scales"]))
    np.testing.assert_allclose(got, np.array(s["points_xy"]), atol=1e-3)


def test_geometry_of_drive_input():
    assert (DRIVE_INPUT.new_w, DRIVE_INPUT.new_h, DRIVE_INPUT.offset_y, DRIVE_INPUT.offset_x) == (640, 266, 107, 0)


def test_no_fixation_stays_zero():
    out = DRIVE_INPUT.to_input(np.array([[0, 0], [100, 100], [0, 50]]))
    assert out[0].tolist() == [0, 0] and out[2].tolist() == [0, 0] and out[1].tolist() != [0, 0]
    assert has_fixation(np.array([[0, 0], [1, 1], [5, 0]])).tolist() == [False, True, False]


@pytest.mark.parametrize("lb", [DRIVE_INPUT, Letterbox(540, 960, 240, 320), Letterbox(480, 360, 240, 320)])
def test_points_round_trip(lb):
    rng = np.random.default_rng(0)
    pts = np.stack([rng.uniform(1, lb.src_w - 1, 50), rng.uniform(1, lb.src_h - 1, 50)], axis=1)
    back = lb.to_source(lb.to_input(pts))
    # Rounding to input pixels loses at most half an input pixel, i.e. half a source pixel / scale.
    assert np.abs(back - pts).max() <= 0.5 / min(lb.scale_x, lb.scale_y) + 1e-9


@pytest.mark.parametrize("lb", [DRIVE_INPUT, Letterbox(480, 360, 240, 320)])
def test_action_point_round_trip_and_range(lb):
    a = np.random.default_rng(1).uniform(-0.99, 0.99, (100, 2))
    p = lb.action_to_point(a)
    assert (p[:, 0] >= lb.offset_x).all() and (p[:, 0] <= lb.offset_x + lb.new_w - 1).all()
    assert (p[:, 1] >= lb.offset_y).all() and (p[:, 1] <= lb.offset_y + lb.new_h - 1).all()
    np.testing.assert_allclose(lb.point_to_action(p), a, atol=1e-9)
    # y is up: a larger sy is higher in the image (smaller row).
    assert lb.action_to_point(np.array([0, 0.5]))[1] < lb.action_to_point(np.array([0, -0.5]))[1]


def test_pillarbox_pads_columns():
    lb = Letterbox(480, 360, 240, 320)
    assert lb.new_h == 240 and lb.new_w == 180 and lb.offset_x == 70 and lb.offset_y == 0
    out = lb.pad_image(np.full((480, 360, 3), 200, np.uint8))
    assert out[:, :70].max() == 0 and out[:, 70:250].min() == 200 and out[:, 250:].max() == 0


def test_normalise_round_trip():
    img = np.random.default_rng(2).integers(0, 256, (8, 10, 3), dtype=np.uint8)
    x = normalise(img)
    assert x.shape == (3, 8, 10) and x.dtype == np.float32
    assert np.array_equal(denormalise(x), img)
    assert prepare_frame(np.zeros((330, 792, 3), np.uint8), DRIVE_INPUT).shape == (3, 480, 640)


def test_crop_to_aspect_cuts_the_excess_centred():
    from drivex.data.preprocess import crop_to_aspect

    c = crop_to_aspect(720, 1280, (330, 792))  # a 16:9 dashcam for a model trained on DADA's 2.4:1
    assert (c.h, c.w, c.x0) == (533, 1280, 0) and c.y0 == (720 - 533) // 2
    frame = np.arange(720 * 1280).reshape(720, 1280)
    assert np.array_equal(c.apply(frame), frame[c.y0:c.y0 + 533])
    assert c.to_crop((640.0, 360.0)) == (640.0, 360.0 - c.y0) and c.to_crop(None) is None
    assert c.to_crop((5.0, 2.0)) == (5.0, 0.0)  # above the crop: onto its edge
    assert c.box_to_crop((10.0, 0.0, 20.0, 719.0)) == (10.0, 0.0, 20.0, 532.0)
    wide = crop_to_aspect(330, 792, (720, 1280))  # the other way: columns go
    assert (wide.h, wide.y0) == (330, 0) and wide.w == round(330 * 1280 / 720) and wide.x0 == (792 - wide.w) // 2
    assert crop_to_aspect(330, 792, (330, 792)) is None and crop_to_aspect(331, 792, (330, 792)) is None


def test_a_cropping_letterbox_fits_its_window_as_a_plain_one_fits_that_picture():
    from drivex.data.preprocess import crop_to_aspect

    pic = Letterbox(55, 132, 240, 320)
    tall = Letterbox(87, 132, 240, 320, crop=crop_to_aspect(87, 132, (55, 132)))  # 16 rows above and below
    geometry = ("new_h", "new_w", "offset_y", "offset_x", "scale_x", "scale_y")
    assert [getattr(tall, g) for g in geometry] == [getattr(pic, g) for g in geometry]
    img = np.random.default_rng(0).integers(0, 256, (55, 132, 3), dtype=np.uint8)
    assert np.array_equal(tall.pad_image(np.pad(img, ((16, 16), (0, 0), (0, 0)))), pic.pad_image(img))
    pts = np.array([[10.0, 5.0], [100.0, 50.0]])
    assert np.array_equal(tall.to_input(pts + [0, 16]), pic.to_input(pts))
    inp = pic.to_input(pts)
    np.testing.assert_allclose(tall.to_source(inp), pic.to_source(inp) + [0, 16])
    assert tall.view_box((10, 20, 50, 60)) == (10.0, 4.0, 50.0, 44.0) and tall.view_wh == (132, 55)
    assert pic.view_box((10, 20, 50, 60)) == (10, 20, 50, 60) and pic.view_wh == (132, 55)
