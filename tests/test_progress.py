"""The status line of long runs (anticipate.app.progress): its numbers, its estimate of the time
left, the rate of plain lines, and the live line on a terminal. Time is driven by a fake clock."""

from __future__ import annotations

import io
import re

import pytest

from anticipate.app.progress import Progress, format_duration


class FakeClock:
    """A wall clock the test moves by hand."""

    def __init__(self, start: float = 1000.0) -> None:
        self.now = start

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


def plain(label: str = "bench carry", **kwargs) -> tuple[Progress, io.StringIO, FakeClock]:
    stream = io.StringIO()
    clock = FakeClock()
    return Progress(label, stream=stream, interactive=False, clock=clock, **kwargs), stream, clock


@pytest.mark.parametrize(("seconds", "text"), [
    (0.0, "0 s"), (42.4, "42 s"), (152.0, "152 s"), (179.4, "179 s"), (180.0, "3.0 min"),
    (210.0, "3.5 min"), (5394.0, "89.9 min"), (5400.0, "1.5 h"), (7560.0, "2.1 h"), (-5.0, "0 s"),
])
def test_durations_read_in_seconds_minutes_hours(seconds, text):
    assert format_duration(seconds) == text


def test_runs_line_shows_count_sim_wall_rtf_and_time_left():
    progress, _, clock = plain(total_runs=40)
    clock.advance(60.0)
    progress.update(runs_done=4, sim_time=150.0)
    # 60 s for 4 runs: 36 runs left take 540 s
    assert progress.line() == "bench carry: 4/40 runs, sim 150 s, wall 60 s, RTF 2.5, ~9.0 min left"


def test_resumed_runs_count_as_done_but_not_in_the_rate():
    progress, _, clock = plain(total_runs=40, runs_skipped=12)
    clock.advance(61.0)
    progress.update(runs_done=4, sim_time=152.0)
    # 24 runs left at 61 / 4 s each (the 12 resumed cost no time of this session)
    assert progress.line() == ("bench carry: 16/40 runs (12 resumed), sim 152 s, wall 61 s, RTF 2.5, "
                               "~6.1 min left")


def test_no_estimate_before_the_first_run_nor_after_the_last():
    progress, _, clock = plain(total_runs=3, runs_skipped=1)
    clock.advance(10.0)
    assert progress.line() == "bench carry: 1/3 runs (1 resumed), wall 10 s"
    progress.update(runs_done=2, sim_time=5.0)
    assert progress.line() == "bench carry: 3/3 runs (1 resumed), sim 5 s, wall 10 s, RTF 0.50"


def test_mission_estimate_is_an_upper_bound_from_the_limit():
    progress, _, clock = plain("demo lab", sim_limit=600.0)
    clock.advance(40.0)
    progress.update(sim_time=100.0)
    # RTF 2.5: the 500 s of simulated time still allowed take at most 200 s
    assert progress.line() == "demo lab: sim 100 s, wall 40 s, RTF 2.5, <= 3.3 min left"
    clock.advance(20.0)
    assert progress.line() == "demo lab: sim 100 s, wall 60 s, RTF 1.7, <= 5.0 min left"


def test_values_not_given_are_kept_and_the_note_is_the_latest():
    progress, _, clock = plain(total_runs=10)
    clock.advance(10.0)
    progress.update(runs_done=1, sim_time=20.0, note="carry seed 3: success")
    progress.update(sim_time=30.0)
    assert progress.line() == "bench carry: 1/10 runs, sim 30 s, wall 10 s, RTF 3.0, ~90 s left"
    progress.update(note="seed 4")
    assert progress.line().endswith("~90 s left; seed 4")


def test_plain_lines_at_most_every_min_interval():
    progress, stream, clock = plain("demo lab", sim_limit=100.0, min_interval=5.0)
    for _ in range(30):  # 30 ticks of 0.5 s wall, 1 s sim
        clock.advance(0.5)
        progress.update(sim_time=2.0 * (clock.now - 1000.0))
    lines = stream.getvalue().splitlines()
    assert lines == ["demo lab: sim 10 s, wall 5 s, RTF 2.0, <= 45 s left",
                     "demo lab: sim 20 s, wall 10 s, RTF 2.0, <= 40 s left",
                     "demo lab: sim 30 s, wall 15 s, RTF 2.0, <= 35 s left"]


def test_force_writes_at_once_and_restarts_the_interval():
    progress, stream, clock = plain(total_runs=4, min_interval=5.0)
    clock.advance(1.0)
    progress.update(runs_done=1, sim_time=3.0, force=True)
    clock.advance(4.5)
    progress.update(runs_done=1)  # 4.5 s after the forced line: not yet
    clock.advance(0.5)
    progress.update(runs_done=1)
    assert stream.getvalue().splitlines() == [
        "bench carry: 1/4 runs, sim 3 s, wall 1 s, RTF 3.0, ~3 s left",
        "bench carry: 1/4 runs, sim 3 s, wall 6 s, RTF 0.50, ~18 s left",
    ]


def test_close_writes_the_last_line_once():
    with plain(total_runs=2)[0] as progress:
        pass
    progress, stream, clock = plain(total_runs=2)
    clock.advance(3.0)
    progress.update(runs_done=2, sim_time=8.0)  # under min_interval: nothing yet
    assert stream.getvalue() == ""
    progress.close()
    progress.close()
    progress.update(runs_done=3, force=True)  # after close: ignored
    assert stream.getvalue() == "bench carry: 2/2 runs, sim 8 s, wall 3 s, RTF 2.7\n"


def test_context_manager_closes():
    stream = io.StringIO()
    clock = FakeClock()
    with Progress("demo lab", stream=stream, interactive=False, clock=clock) as progress:
        clock.advance(2.0)
        progress.update(sim_time=1.0)
    assert stream.getvalue() == "demo lab: sim 1 s, wall 2 s, RTF 0.50\n"


def test_plain_print_goes_to_its_file_untouched():
    progress, stream, _ = plain()
    out = io.StringIO()
    progress.print("[   12.0 s] placed table_2 in slot T1", file=out)
    assert out.getvalue() == "[   12.0 s] placed table_2 in slot T1\n"
    assert stream.getvalue() == ""


def test_default_stream_is_stderr_never_stdout(capsys):
    clock = FakeClock()
    progress = Progress("demo lab", clock=clock)
    progress.print("a mission line")
    clock.advance(1.0)
    progress.close()
    captured = capsys.readouterr()
    assert captured.out == "a mission line\n"
    assert captured.err == "demo lab: wall 1 s\n"


def test_interactive_line_renders_through_rich_with_prints_above(monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    stream = io.StringIO()
    clock = FakeClock()
    progress = Progress("bench carry", total_runs=4, stream=stream, interactive=True, clock=clock)
    assert progress.interactive
    clock.advance(10.0)
    progress.update(runs_done=1, sim_time=20.0, force=True)
    progress.print("carry seed 1: success", file=stream)
    clock.advance(10.0)
    progress.update(runs_done=2, sim_time=40.0)
    progress.close()
    progress.close()
    text = stream.getvalue()
    assert "\x1b[" in text  # drawn in place with cursor controls, not as plain lines
    # what stays on the screen: each \r returns to the line's start, each erase clears it
    screen: list[str] = [""]
    for piece in re.split(r"(\n|\r|\x1b\[[0-9;?]*[A-Za-z])", text):
        if piece == "\n":
            screen.append("")
        elif piece in ("\r", "\x1b[2K"):
            screen[-1] = ""
        elif not piece.startswith("\x1b"):
            screen[-1] += piece
    assert [line for line in screen if line] == [
        "carry seed 1: success",
        "bench carry: 2/4 runs, sim 40 s, wall 20 s, RTF 2.0, ~20 s left",
    ]
    assert "bench carry: 1/4 runs, sim 20 s, wall 10 s, RTF 2.0, ~30 s left" in text


def test_interactive_print_to_another_file_that_is_no_terminal_stays_there():
    stream = io.StringIO()
    out = io.StringIO()
    with Progress("demo lab", stream=stream, interactive=True, clock=FakeClock()) as progress:
        progress.print("a mission line", file=out)
    assert out.getvalue() == "a mission line\n"
    assert "a mission line" not in stream.getvalue()


def test_not_a_terminal_means_plain_lines():
    stream = io.StringIO()
    progress = Progress("demo lab", stream=stream, clock=FakeClock())
    assert not progress.interactive
    progress.close()
    assert stream.getvalue() == "demo lab: wall 0 s\n"


def test_placement_lines_show_the_true_error_in_simulation():
    from anticipate.app.progress import with_true_placement
    from anticipate.scene import ObjectClass, Slot

    lines = []
    truth = {"table_1": (10.22, 2.1, 1.5708)}
    handle = with_true_placement(lines.append, lambda oid: truth[oid],
                                 [Slot("slot_t3", ObjectClass.TABLE, 10.2, 2.1, 1.5708)])
    handle("[  246.4 s] placed table_1 in slot slot_t3 (estimate 0.018 m, 0.0 deg, seen by the "
           "sensor network); 2 slots left")
    handle("[  246.4 s] placed table_9 in slot slot_t3 (estimate 0.018 m, 0.0 deg); 2 slots left")
    handle("[  250.0 s] chair task: chair_2 -> slot slot_c2")
    assert lines[0].endswith("2 slots left; true 0.020 m, 0.0 deg")
    assert lines[1:] == ["[  246.4 s] placed table_9 in slot slot_t3 (estimate 0.018 m, 0.0 deg); 2 slots left",
                         "[  250.0 s] chair task: chair_2 -> slot slot_c2"]
