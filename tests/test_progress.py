"""Progress bars: redrawn in place on a terminal, rare when stderr is a log file or a pipe."""

from __future__ import annotations

import io

from umsnn_mj.progress import FILE_INTERVAL_S, bar


class _Tty(io.StringIO):
    def isatty(self):
        return True


def _redraws(text: str) -> int:
    return text.count("\r")


def test_a_bar_into_a_file_prints_its_first_and_last_state_only():
    f = io.StringIO()
    with bar(total=10_000, file=f, unit="step") as b:
        for _ in range(10_000):
            b.update(1)
    out = f.getvalue()
    assert b.mininterval == FILE_INTERVAL_S and b.maxinterval == FILE_INTERVAL_S
    assert _redraws(out) <= 3  # the start, the end and the close; no redraw in between (< 30 s)
    assert "10000/10000" in out and out.isascii()


def test_a_bar_on_a_terminal_keeps_its_settings():
    f = _Tty()
    with bar(total=10, file=f, mininterval=0.5) as b:
        b.update(10)
    assert b.mininterval == 0.5
