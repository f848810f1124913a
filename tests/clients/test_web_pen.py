"""The pen of the web page: one viewer writes, the others watch, a free pen goes to whoever acts."""

from __future__ import annotations

from clients.web_pen import Pen


def test_one_viewer_holds_the_pen_and_a_free_pen_goes_to_whoever_acts() -> None:
    pen = Pen()
    pen.join(0)
    pen.join(1)
    assert pen.holder == 0 and not pen.take(1) and "read-only" in pen.words(1)
    assert "hold the pen" in pen.words(0)
    pen.leave(0)
    assert pen.holder is None and "free" in pen.words(1)
    assert pen.take(1) and pen.holder == 1
    pen.release(0)  # not the holder: nothing happens
    assert pen.holder == 1
    pen.release(1)
    assert pen.holder is None
