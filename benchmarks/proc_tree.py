"""``/proc`` readings the mission benchmarks share (``sitl_mission.py``, ``px4_mission.py``):
the descendants of a process, and one process's CPU time, resident memory and group."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

TICK = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (children, their children, ...), as ``/proc`` lists them now."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        for c in map(int, kids):
            out.append(c)
            todo.append(c)
    return out


def sample(pid: int, group_of: Callable[[str, list[bytes]], str]) -> tuple[float, int, str] | None:
    """``(cpu seconds, rss bytes, group)`` of one process, or None when it is gone;
    ``group_of(executable name, command line words)`` names its group."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        statm = Path(f"/proc/{pid}/statm").read_text().split()
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / TICK
    rss = int(statm[1]) * PAGE
    return cpu, rss, group_of(os.path.basename(cmd[0].decode(errors="replace")), cmd)
