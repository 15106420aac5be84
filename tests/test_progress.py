"""Progress bars read on a terminal and in a file (ray job logs, `make run > log`)."""

import io

from rapolicy_ray.core.progress import bar


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bar_written_to_a_file_is_a_few_plain_lines():
    out = io.StringIO()
    b = bar(total=5000, desc="demos", unit="ep", stream=out)
    for _ in range(5000):
        b.update(1)
    b.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and 1 <= len(lines) <= 3, lines
    assert lines[-1].startswith("demos") and "5000/5000" in lines[-1]


def test_on_a_terminal_it_is_a_live_bar_and_off_it_prints_nothing():
    tty = Terminal()
    b = bar(total=3, desc="sft", unit="step", stream=tty)
    for _ in range(3):
        b.update(1)
    b.close()
    assert "\r" in tty.getvalue() and "3/3" in tty.getvalue()
    quiet = io.StringIO()
    b = bar(range(3), desc="sft", unit="step", enabled=False, stream=quiet)
    assert list(b) == [0, 1, 2] and quiet.getvalue() == ""
