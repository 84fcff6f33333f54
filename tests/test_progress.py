"""The progress bar written into a log (not a terminal): plain lines, each said once."""

from drivex.training.progress import Progress


def test_a_log_gets_plain_lines_and_the_last_one_once(capsys, monkeypatch):
    monkeypatch.setattr(Progress, "LOG_EVERY_S", 0.0)  # a line at every item
    bar = Progress(range(3), "work")
    for _ in bar:
        bar.set(loss=0.5)
    lines = capsys.readouterr().err.splitlines()
    assert [ln.split(" [")[0] for ln in lines] == ["work"] * 3  # items 1-3; the end adds no copy of the third
    assert all("\r" not in ln and "\033" not in ln for ln in lines) and "3/3" in lines[-1]
    monkeypatch.setattr(Progress, "LOG_EVERY_S", 1e9)  # no line while working: the end still says where it got
    for _ in Progress(range(2), "quiet"):
        pass
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("quiet [") and "2/2" in lines[0]
