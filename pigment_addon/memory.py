"""The process's memory around a click (no Blender data): free heap pages back to the system.

A click's largest buffer is the float32 copy of Blender's pixels that ``foreach_get`` needs
(256 MB at 4K, ``material_io.read_pixels``); what the process holds besides it at that
moment is the peak (docs/performance.md, issue 14).
"""
from __future__ import annotations

import sys

__all__ = ["return_freed_memory"]


def return_freed_memory() -> None:
    """Give the C heap's free memory back to the system (glibc's ``malloc_trim``; nothing
    on other systems). What a click frees (band buffers of the PNG writer's threads, texel
    lists, tiles, the parked PNG memo) otherwise stays in the process, ~40 MB at 4K, and
    adds to the next peak. Takes microseconds."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):     # not glibc (musl): nothing to trim
        pass
