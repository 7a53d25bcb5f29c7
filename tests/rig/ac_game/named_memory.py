"""Stand-in for Windows' named shared memory, as the plugin's ``sim_info.py`` opens it.

``sim_info`` calls ``mmap.mmap(0, size, "acpmf_physics")``: on Windows the third argument
names a mapping the game writes; Linux's ``mmap`` has no names. ``game.py`` installs this
module as ``mmap`` in the plugin's process, so ``sim_info`` runs unmodified: each name is
one zeroed buffer, which ``sim_info``'s ctypes structures map (``from_buffer``) and the
stand-in game writes through those same structures.
"""

from __future__ import annotations

ACCESS_WRITE = 2
_pages: dict[str, _Page] = {}


class _Page(bytearray):
    """One named mapping: a writable buffer with the ``close`` a mapping has."""

    def close(self) -> None:
        """Nothing to release (the page lives as long as the process)."""


def mmap(fileno: int, length: int, tagname: str | None = None, *args: object) -> _Page:
    """The mapping named ``tagname`` (made zeroed on first use), at least ``length`` bytes."""
    page = _pages.get(tagname or "")
    if page is None or len(page) < length:
        page = _pages[tagname or ""] = _Page(length)
    return page
