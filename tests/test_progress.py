"""tools.progress: a status line on a terminal, nothing on a pipe or a file; the lines a command always
printed (one per finished run) go out either way."""

from __future__ import annotations

import io
import os
import select

import pytest

from tools.progress import CLEAR_LINE, Progress, Rate, clock, count_line, is_terminal, time_left


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def read_all(fd: int) -> str:
    """What the terminal's other side has received (a pty hands it over in pieces)."""
    chunks = []
    while select.select([fd], [], [], 0.5)[0]:
        chunks.append(os.read(fd, 4096))
    return b"".join(chunks).decode()


def test_without_a_terminal_the_status_line_is_never_written():
    out = io.StringIO()
    bar = Progress(out)
    assert not bar.enabled
    bar.update("t = 5.0 s follow", force=True)
    bar.note("  steady   1/4   nlgl")
    bar.close()
    assert out.getvalue() == "  steady   1/4   nlgl\n"  # the run's line alone, no carriage return


def test_on_a_pseudo_terminal_the_line_redraws_in_place():
    master, slave = os.openpty()
    try:
        with os.fdopen(slave, "w", closefd=False) as tty:
            assert is_terminal(tty)
            with Progress(tty) as bar:
                assert bar.enabled
                bar.update("runs 1/4")
                bar.note("  run one done")
            written = read_all(master)
    finally:
        os.close(master)
        os.close(slave)
    # the line drawn, cleared for the permanent line, drawn again under it, cleared at the end
    # (the terminal's line discipline turns "\n" into "\r\n")
    assert written == (CLEAR_LINE + "runs 1/4" + CLEAR_LINE + "  run one done\r\n" + "runs 1/4" + CLEAR_LINE)


def test_redraws_are_rationed_by_the_wall_clock():
    out, clk = io.StringIO(), FakeClock()
    bar = Progress(out, enabled=True, min_interval_s=0.5, clock=clk)
    bar.update("a")
    clk.now += 0.2
    bar.update("b")  # too soon: dropped
    clk.now += 0.4
    bar.update("c")
    bar.update("d", force=True)
    assert out.getvalue() == CLEAR_LINE + "a" + CLEAR_LINE + "c" + CLEAR_LINE + "d"


def test_a_line_longer_than_the_terminal_is_cut_to_one_row(monkeypatch):
    monkeypatch.setenv("COLUMNS", "20")
    out = io.StringIO()
    Progress(out, enabled=True).update("x" * 50)
    assert out.getvalue() == CLEAR_LINE + "x" * 18 + "…"  # 19 columns: the cursor keeps the 20th


def test_a_closed_or_plain_stream_is_no_terminal():
    closed = io.StringIO()
    closed.close()
    assert not is_terminal(closed) and not is_terminal(object())


@pytest.mark.parametrize("seconds,text", [(0, "0:00"), (59.6, "1:00"), (420, "7:00"), (3725, "1:02:05")])
def test_clock(seconds, text):
    assert clock(seconds) == text


def test_time_left_is_the_rate_so_far():
    assert time_left(3, 24, 60.0) == pytest.approx(420.0)  # 20 s a run, 21 to go
    assert time_left(0, 24, 60.0) is None
    assert count_line("steady", 3, 24, 60.0) == "steady: 3/24 runs · 1:00 elapsed · ~7:00 left"
    assert count_line("steady", 24, 24, 480.0) == "steady: 24/24 runs · 8:00 elapsed"


def test_rate_counts_from_its_first_reading():
    clk = FakeClock()
    rate = Rate(clk)
    assert rate.left(2.0, 12.0) is None  # γ 2 at the first reading: the work done before is not timed
    clk.now += 10.0
    assert rate.left(4.0, 12.0) == pytest.approx(40.0)  # 2 in 10 s, 8 to go
