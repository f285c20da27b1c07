"""The message row's model: the most important current problem, by cause."""

from __future__ import annotations

from imu_tui.tui.problems import ERROR, HINT, WARNING, Problems


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        self.t += 1.0
        return self.t


def test_the_row_shows_the_highest_level_then_the_newest_and_counts_the_rest():
    p = Problems(clock=Clock())
    assert p.row() == ("", 0)
    p.set("parse", "non-UTF-8 bytes (wrong baud rate?)", WARNING)
    p.set("link", "link lost: refused", ERROR)
    p.set("capture-wait", "connect first", HINT)
    text, level = p.row()
    assert level == ERROR and text.startswith("⚠ link lost: refused") and "(+2" in text
    p.set("input", "q must be a number", ERROR)  # newer, same level: it wins
    assert p.row()[0].startswith("⚠ q must be a number")
    assert p.current() == [
        "q must be a number",
        "link lost: refused",
        p.current()[2],
        p.current()[3],
    ]
    assert set(p.current()[2:]) == {"non-UTF-8 bytes (wrong baud rate?)", "connect first"}


def test_a_problem_goes_only_with_its_cause_and_a_note_shows_only_without_problems():
    p = Problems(clock=Clock())
    p.note("capturing 2 s for the bias…", cause="capture")
    assert p.row() == ("capturing 2 s for the bias…", 0)
    p.set("link", "connection refused")
    p.note("velocities reset")  # a newer note does not hide or clear the problem
    assert "connection refused" in p.row()[0]
    p.clear("input", "parse")  # other causes: nothing changes
    assert "connection refused" in p.row()[0]
    p.clear("link")
    assert p.row() == ("velocities reset", 0)
    # a capture's problem supersedes the capture's own note
    p.note("capturing 2 s for the bias…", cause="capture")
    p.set("capture", "bias capture refused: the board moved")
    p.clear("capture")
    assert p.row() == ("", 0)


def test_the_history_keeps_every_new_text_once_with_its_time_and_is_bounded():
    p = Problems(clock=Clock())
    for _ in range(3):  # the same problem posted again and again: logged once
        p.set("link", "connection refused")
    p.clear("link")
    p.set("link", "connection refused")  # again after it cleared: a new entry
    p.note("connected")
    lines = p.lines()
    assert len(lines) == 3 and lines[0].endswith("error   connection refused")
    assert lines[-1].endswith("note    connected")
    for i in range(2000):
        p.note(f"n{i}")
    assert len(p.history) == 500 and p.lines()[-1].endswith("n1999")
