import json
import subprocess
import sys

import numpy as np
import pytest
from dada_fixture import make_dada, write_video

from drivex.data.dad import DadDataset
from drivex.data.dada import DadaDataset
from drivex.data.datasets import detect_kind, open_dataset, phase_variants
from drivex.data.preprocess import Letterbox
from drivex.errors import DataError


def drivex(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd)


def test_frame_fixation_pairing_is_line_k_plus_1_for_frame_k(tiny_dada):
    ds = DadaDataset(tiny_dada, "training", interval=5)
    clip = ds[0]
    assert clip.clip_id == "1/001" and list(clip.frame_indices) == [0, 5, 10, 15, 20, 25]
    for step, frame in enumerate(clip.frames()):
        k = frame.index
        assert abs(int(frame.rgb.mean()) - 8 * k % 256) <= 2           # the decoded frame is frame k
        expected = [0, 0] if k % 7 == 0 else [10 + k, 20 + k]         # ... paired with line k + 1
        assert clip.fixations[step].tolist() == expected


def test_clip_derived_fields(tiny_dada):
    clip = DadaDataset(tiny_dada, "testing", interval=5)[0]
    assert (clip.label, clip.start, clip.end, clip.toa_frame) == (1, 2, 27, 15)
    assert clip.toa_step == (15 - 2) // 5 == 2
    assert clip.num_steps == 6 and clip.step_fps == pytest.approx(6.0)
    assert clip.video_size == (64, 32)
    assert clip.toa_s == pytest.approx(2 / 6)


def test_deduplication_keeps_first_line_per_video_and_label(tiny_dada):
    assert [c.clip_id for c in DadaDataset(tiny_dada, "training")] == ["1/001", "2/003"]
    assert DadaDataset(tiny_dada, "training")[0].start == 0
    all_lines = DadaDataset(tiny_dada, "training", deduplicate_lines=False)
    assert [c.start for c in all_lines] == [0, 5, 0]


def test_non_accident_clip(tiny_dada):
    clip = DadaDataset(tiny_dada, "training")[1]
    assert clip.label == 0 and clip.toa_step == -1 and clip.toa_s == pytest.approx(-1 / 6)


def test_attention_maps_and_input_fixations(tiny_dada):
    clip = DadaDataset(tiny_dada, "training", interval=5)[0]
    maps = clip.attention_maps(size_hw=(8, 16))
    assert maps.shape == (6, 8, 16) and maps.dtype == np.float32
    np.testing.assert_allclose(maps[:, 0, 0], [(k % 2) * 1.0 for k in clip.frame_indices], atol=0.05)
    fix = clip.fixations_input(Letterbox(32, 64, 48, 64))
    assert fix[0].tolist() == [0, 0] and fix[1].tolist() == [15, 8 + 25]


def test_offset_samples_the_same_stretch_later_with_its_own_frames_and_fixations(tiny_dada):
    base = DadaDataset(tiny_dada, "training", interval=5)
    later = DadaDataset(tiny_dada, "training", interval=5, offset=3)
    clip = later[0]
    assert clip.clip_id == base[0].clip_id and list(clip.frame_indices) == [3, 8, 13, 18, 23, 28]
    assert (clip.end, clip.toa_frame, clip.toa_step) == (29, 20, (20 - 3) // 5)
    for step, frame in enumerate(clip.frames()):
        k = frame.index
        assert abs(int(frame.rgb.mean()) - 8 * k % 256) <= 2
        assert clip.fixations[step].tolist() == ([0, 0] if k % 7 == 0 else [10 + k, 20 + k])
    with pytest.raises(DataError, match=r"offset must lie in \[0, 4\]"):
        DadaDataset(tiny_dada, "training", interval=5, offset=5)


def test_offset_leaves_out_clips_it_would_empty_or_push_past_their_accident(tmp_path):
    root = make_dada(tmp_path / "d", {"training": ["1/001 1 0 29 2", "2/002 0 10 11 -1", "3/003 0 0 29 -1"]})
    assert [c.clip_id for c in open_dataset(root, "training", interval=5, offset=2)] == ["1/001", "3/003"]
    assert [c.clip_id for c in open_dataset(root, "training", interval=5, offset=3)] == ["3/003"]


def test_phase_variants_group_every_phase_of_each_clip_itself_first(tmp_path):
    root = make_dada(tmp_path / "d", {"training": ["1/001 1 0 29 2", "3/003 0 0 29 -1"]})
    clips = list(open_dataset(root, "training", interval=5))
    groups = phase_variants(root, "training", clips[1:], interval=5)
    assert len(groups) == 1 and [c.start for c in groups[0]] == [0, 1, 2, 3, 4]
    assert groups[0][0] is clips[1] and {c.clip_id for c in groups[0]} == {"3/003"}
    assert [c.start for c in phase_variants(root, "training", clips, interval=5)[0]] == [0, 1, 2]
    assert [len(g) for g in phase_variants(root, "training", clips, interval=1)] == [1, 1]


def test_full_size_video_size_read_from_the_video(tmp_path):
    root = make_dada(tmp_path / "big", {"testing": ["5/010 1 0 9 4"]}, n_frames=10, size_wh=(158, 66))
    assert DadaDataset(root, "testing")[0].video_size == (158, 66)


def test_dad_reader(tmp_path):
    for folder, n in [("positive", 100), ("negative", 100)]:
        write_video(tmp_path / "dad" / "testing" / folder / f"{folder[:3]}1.mp4", n, fps=20)
    assert detect_kind(tmp_path / "dad") == "dad"
    ds = DadDataset(tmp_path / "dad", "testing")
    pos, neg = ds.clips
    assert (pos.label, pos.toa_frame, pos.toa_step, pos.num_steps) == (1, 90, 90, 100)
    assert (neg.label, neg.toa_step) == (0, -1) and pos.fixations is None
    assert open_dataset(tmp_path / "dad", "testing", interval=5)[0].toa_step == 18
    shifted = open_dataset(tmp_path / "dad", "testing", interval=5, offset=4)[0]
    assert (shifted.start, shifted.toa_step) == (4, (90 - 4) // 5)


def test_data_info_json(tiny_dada):
    out = drivex("data", "info", tiny_dada, "--json")
    assert out.returncode == 0, out.stderr
    records = json.loads(out.stdout)
    assert [r["id"] for r in records] == ["1/001", "2/003", "1/002"]
    r = records[0]
    assert set(r) == {"id", "split", "label", "start", "end", "toa_frame", "toa_step", "num_steps", "step_fps",
                      "video_size", "fixations"}
    assert r["split"] == "training" and r["video_size"] == [64, 32] and r["toa_step"] == 4
    assert r["fixations"][:2] == [[0, 0], [15, 25]] and len(r["fixations"]) == r["num_steps"]


def test_data_info_text_and_options(tiny_dada):
    out = drivex("data", "info", tiny_dada, "--split", "testing", "--interval", "3")
    assert out.returncode == 0, out.stderr
    assert "testing: 1 clips (1 accident, 0 without)" in out.stdout
    assert "training" not in out.stdout.split("\n", 1)[1]


def _edit(path, old, new):
    path.write_text(path.read_text().replace(old, new))


@pytest.mark.parametrize("breakage, expected", [
    (lambda r: None, "dataset root not found"),
    (lambda r: (r / "training" / "training.txt").unlink(), "training.txt: phase file not found"),
    (lambda r: _edit(r / "training" / "training.txt", "2/003 0 0 24 -1", "2/003 0 zero 24"),
     "training.txt:3: malformed line"),
    (lambda r: _edit(r / "training" / "training.txt", "2/003 0 0 24 -1", "2/003 0 0 99 -1"),
     "training.txt:3: clip end frame 99 is beyond"),
    (lambda r: _edit(r / "training" / "training.txt", "1/001 1 0 29 20", "1/001 1 0 29 40"),
     "training.txt:1: accident frame"),
    (lambda r: (r / "training" / "rgb_videos" / "2" / "003.avi").unlink(), "training.txt:3: video not found"),
    (lambda r: (r / "training" / "rgb_videos" / "2" / "003.avi").write_bytes(b"\0garbage" * 50),
     "training.txt:3: .*003.avi: cannot decode"),
    (lambda r: _edit(r / "training" / "coordinate" / "1" / "001_coordinate.txt", "13,23", "13;x"),
     "001_coordinate.txt:4: malformed fixation"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, breakage, expected):
    root = make_dada(tmp_path / "d") if "root not found" not in expected else tmp_path / "missing"
    breakage(root)
    out = drivex("data", "info", root)
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
    import re
    assert re.search(expected, out.stderr), out.stderr


def test_not_a_dataset(tmp_path):
    with pytest.raises(DataError, match="not a dataset"):
        detect_kind(tmp_path)


def _dad_tree(root, positive_frames=100):
    write_video(root / "testing" / "positive" / "000001.mp4", positive_frames, fps=20)
    write_video(root / "testing" / "negative" / "000002.mp4", 100, fps=20)
    return root / "testing"


def test_dad_clip_as_explain_annotations(tmp_path):
    from drivex.explain.ground_truth import load_clip_annotations

    split = _dad_tree(tmp_path / "dad")
    pos = load_clip_annotations(split / "positive" / "000001.mp4", split / "positive" / "000001.mp4")
    assert (pos.label, pos.toa_frame, pos.fixations, pos.hazard_boxes) == (1, 90, None, None)
    assert pos.ground_truth(20.0).toa_s == 4.5
    named = load_clip_annotations(split / "positive" / "000001")  # the clip without its video's ending
    assert (named.label, named.toa_frame) == (1, 90)
    neg = load_clip_annotations(split / "negative" / "000002.mp4")
    assert (neg.label, neg.toa_frame) == (0, None) and neg.ground_truth(20.0).toa_s is None


def test_dad_annotations_refuse_another_video_and_a_short_positive(tmp_path):
    from drivex.explain.ground_truth import load_clip_annotations

    split = _dad_tree(tmp_path / "dad", positive_frames=60)
    with pytest.raises(DataError, match="DAD's accident frame is 90"):
        load_clip_annotations(split / "positive" / "000001.mp4")
    other = tmp_path / "other.mp4"
    write_video(other, 80, fps=20)
    with pytest.raises(DataError, match="not this video's"):
        load_clip_annotations(split / "negative" / "000002.mp4", other)
    with pytest.raises(DataError, match="no video of this name"):
        load_clip_annotations(split / "negative" / "000009")


def test_dad_annotations_by_a_relative_path_and_not_for_a_dada_layout(tmp_path, monkeypatch):
    from drivex.explain.ground_truth import load_clip_annotations

    split = _dad_tree(tmp_path / "dad")
    monkeypatch.chdir(split / "positive")
    assert load_clip_annotations("000001.mp4").toa_frame == 90  # as `cd testing/positive; drivex explain ...`
    write_video(split / "positive" / "000001.avi", 100, fps=20)
    with pytest.raises(DataError, match="2 videos of this name"):
        load_clip_annotations(split / "positive" / "000001")
    (split / "positive" / "notes.txt").write_text("x")
    with pytest.raises(DataError, match="not a video"):
        load_clip_annotations(split / "positive" / "notes.txt")
    # a DADA-layout split whose category folder happens to be called "positive" is read as DADA's
    root = make_dada(tmp_path / "dada", {"testing": ["positive/001 1 0 29 20"]})
    ann = load_clip_annotations(root / "testing" / "positive" / "001")
    assert (ann.label, ann.toa_frame) == (1, 20) and ann.fixations is not None


def test_explain_reads_a_dad_clip_s_accident_time(tmp_path):
    split = _dad_tree(tmp_path / "dad")
    video = split / "positive" / "000001.mp4"
    res = drivex("explain", video, "--annotations", video, "--json", "--rrd", tmp_path / "o.rrd")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["toa_s"] == 4.5


@pytest.mark.parametrize("split", ["", " ", "..", "../testing", "testing/"])
def test_a_split_is_a_folder_name(tiny_dada, split):
    with pytest.raises(DataError, match="split must be the name of a folder in the dataset"):
        open_dataset(tiny_dada, split)
    res = drivex("oracle", tiny_dada, "--split", split)
    assert res.returncode == 2 and "split must be the name of a folder" in res.stderr and "Traceback" not in res.stderr


def test_annotations_of_a_path_that_is_not_there_say_so(tmp_path):
    from drivex.explain.ground_truth import load_clip_annotations

    with pytest.raises(DataError, match="no such file or folder"):
        load_clip_annotations(tmp_path / "nowhere" / "rgb_videos" / "1" / "001.avi")
    (tmp_path / "loose.avi").write_bytes(b"")
    with pytest.raises(DataError, match="cannot tell which DADA clip this is"):
        load_clip_annotations(tmp_path / "loose.avi")
