"""Who may critique on the web page: several people may watch one session, one holds the pen."""

from __future__ import annotations


class Pen:
    """Who may critique: one viewer at a time. The first viewer holds it; a holder may release
    it; when the holder leaves it is free, and the first viewer to act on a free pen takes it."""

    def __init__(self) -> None:
        self.holder: int | None = None
        self.viewers: list[int] = []

    def join(self, viewer: int) -> None:
        """A viewer opened the page."""
        self.viewers.append(viewer)
        if self.holder is None and len(self.viewers) == 1:
            self.holder = viewer

    def leave(self, viewer: int) -> None:
        """A viewer closed the page."""
        self.viewers = [v for v in self.viewers if v != viewer]
        if self.holder == viewer:
            self.holder = None

    def take(self, viewer: int) -> bool:
        """Whether the viewer holds the pen now (it takes a free pen)."""
        if self.holder is None:
            self.holder = viewer
        return self.holder == viewer

    def release(self, viewer: int) -> None:
        """The holder puts the pen down."""
        if self.holder == viewer:
            self.holder = None

    def words(self, viewer: int) -> str:
        """What the pen means for a viewer, in markdown."""
        if self.holder == viewer:
            return f"You are viewer {viewer} and **hold the pen**: your clicks are sent."
        if self.holder is None:
            return f"You are viewer {viewer}. **The pen is free**: the first to click takes it."
        return (
            f"You are viewer {viewer}: **read-only**, viewer {self.holder} holds the pen. "
            "You see what they do and can take the pen once it is free."
        )
