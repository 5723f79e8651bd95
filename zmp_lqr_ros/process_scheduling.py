"""
Real-time scheduling of a node process: every thread of it on SCHED_FIFO.

On the demo's 2-core machine the simulator keeps one core busy and the other
processes share the second. A replan (about 0.6 ms of CPU) then often waits
behind another runnable thread: Linux's fair scheduler lets a thread that
wakes up (the simulator's loop after its real-time pause, the recorder when
a message arrives) preempt the planner in the middle of its DDS write, and
the planner gets its core back only after that thread's slice, a few ms.
With SCHED_FIFO the planner's threads run before every fair-scheduled
thread as soon as they are runnable, so a replan's wall time is its CPU
time (doc/demo.md#scheduling-the-planner, with the measurements).

Setting a real-time policy needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at
least the priority (``ulimit -r``; ``@realtime - rtprio 99`` in
/etc/security/limits.conf on a robot computer): without either,
:func:`set_fifo` reports why and changes nothing.
"""

import os
from pathlib import Path
from typing import List, Optional, Tuple

#: SCHED_FIFO priorities Linux accepts
FIFO_PRIORITY_RANGE = (1, 99)


def thread_ids(pid: int) -> List[int]:
    """Return the ids of the threads of process ``pid`` (empty once it has exited)."""
    try:
        return sorted(int(tid) for tid in os.listdir(f'/proc/{pid}/task'))
    except (FileNotFoundError, ProcessLookupError):
        return []


def set_fifo(pid: int, priority: int) -> Tuple[int, Optional[str]]:
    """
    Put every thread of process ``pid`` on SCHED_FIFO at ``priority``.

    Threads the process creates later inherit the policy from their creator.
    Returns (threads changed, None) or (threads changed before it failed, the
    reason); a thread that ends meanwhile is skipped.
    """
    low, high = FIFO_PRIORITY_RANGE
    if not low <= int(priority) <= high:
        raise ValueError(f'SCHED_FIFO priority must be in [{low}, {high}], got {priority}')
    changed = 0
    param = os.sched_param(int(priority))
    for tid in thread_ids(pid):
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:
            continue
        except PermissionError as err:
            return changed, (f'SCHED_FIFO not permitted ({err.strerror}): it needs '
                             f'CAP_SYS_NICE or an RLIMIT_RTPRIO >= {priority} (ulimit -r)')
        changed += 1
    if not changed:
        return 0, f'process {pid} has no threads (exited?)'
    return changed, None


def policy_name(policy: int) -> str:
    """Return 'SCHED_FIFO' etc. for a policy number of os.sched_getscheduler."""
    names = {getattr(os, n): n for n in ('SCHED_OTHER', 'SCHED_BATCH', 'SCHED_IDLE',
                                         'SCHED_FIFO', 'SCHED_RR') if hasattr(os, n)}
    return names.get(policy, f'policy {policy}')


def describe(pid: int) -> str:
    """Say how the threads of ``pid`` are scheduled now, e.g. 'SCHED_FIFO 10 (17 threads)'."""
    seen = {}
    for tid in thread_ids(pid):
        try:
            key = (policy_name(os.sched_getscheduler(tid)),
                   os.sched_getparam(tid).sched_priority)
        except (ProcessLookupError, PermissionError):
            continue
        seen[key] = seen.get(key, 0) + 1
    if not seen:
        return 'unknown (no threads)'
    return ', '.join(f'{name}{" %d" % prio if prio else ""} ({n} threads)'
                     for (name, prio), n in sorted(seen.items()))


def is_linux() -> bool:
    """Tell whether /proc has per-thread entries (the scheduling calls are Linux's)."""
    return Path('/proc/self/task').is_dir() and hasattr(os, 'sched_setscheduler')
