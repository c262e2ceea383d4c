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


class GroupSampler:
    """CPU and memory of a process tree by group, sampled again and again: ``root`` itself is the
    group ``"simhost"``, its descendants ``group_of``'s groups (``"other"`` is not counted).
    Per group: CPU percent of one core per sample (summed over the group), the peak resident
    memory in all and of the largest process, the most processes seen at once."""

    def __init__(
        self, root: int, groups: tuple[str, ...], group_of: Callable[[str, list[bytes]], str]
    ) -> None:
        self.root, self.groups, self.group_of = root, groups, group_of
        self.cpu_pct: dict[str, list[float]] = {g: [] for g in groups}
        self.rss_peak = dict.fromkeys(groups, 0)
        self.rss_one = dict.fromkeys(groups, 0)
        self.counts = dict.fromkeys(groups, 0)
        self._prev: dict[int, float] = {}
        self._last_s: float | None = None

    def sample(self, now_s: float, wait_for: str | None = None) -> None:
        """One sample at monotonic time ``now_s``; with ``wait_for``, nothing is kept until a
        process of that group is seen (before the fleet started)."""
        dt = None if self._last_s is None else now_s - self._last_s
        self._last_s = now_s
        tot = dict.fromkeys(self.groups, 0.0)
        rss = dict.fromkeys(self.groups, 0)
        n = dict.fromkeys(self.groups, 0)
        for pid in [self.root, *descendants(self.root)]:
            s = sample(pid, self.group_of)
            if s is None:
                continue
            cpu, r, group = s
            group = "simhost" if pid == self.root else group
            if group not in tot:
                continue
            if pid in self._prev and dt:
                tot[group] += (cpu - self._prev[pid]) / dt * 100.0
            self._prev[pid] = cpu
            rss[group] += r
            self.rss_one[group] = max(self.rss_one[group], r)
            n[group] += 1
        if wait_for is not None and n[wait_for] == 0 and not self.cpu_pct[wait_for]:
            return
        for g in self.groups:
            self.cpu_pct[g].append(tot[g])
            self.rss_peak[g] = max(self.rss_peak[g], rss[g])
            self.counts[g] = max(self.counts[g], n[g])

    def lines(self) -> list[str]:
        """One line a group: mean and peak CPU (of the samples above zero), peak memory."""
        out = []
        for g in self.groups:
            vals = [v for v in self.cpu_pct[g] if v > 0] or [0.0]
            out.append(
                f"{g:10s} x{self.counts[g] or 1:<3d} CPU mean {sum(vals) / len(vals):6.1f} % peak "
                f"{max(vals):6.1f} % of one core; RSS peak {self.rss_peak[g] / 2**20:7.1f} MiB in "
                f"all, {self.rss_one[g] / 2**20:6.1f} MiB the largest one"
            )
        return out
