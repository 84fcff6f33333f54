"""This process's age and peak memory, read from the OS (Linux /proc; None elsewhere)."""

from __future__ import annotations

import os
import resource
import sys


def process_age_s() -> float | None:
    """Seconds since this process started (interpreter start-up and imports included), or None."""
    try:
        with open("/proc/self/stat") as f:
            # the command name (field 2) may hold spaces; fields after its closing parenthesis are fixed
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None
    return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, MiB (ru_maxrss is KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1 << 20) if sys.platform == "darwin" else peak / 1024
