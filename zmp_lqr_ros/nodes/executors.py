"""
The executor of the nodes with high-rate subscriptions (the planner, the demo's recorder).

rclpy's Python executors rebuild a wait set for every callback; at the bridge's sensing
rates (5 topics at 250 Hz plus /clock) that cost the planner about 0.6 CPU s per second,
a third of this project's 2-core machine, next to a simulator that must keep real time
(doc/bridge.md#executors). ``rclpy.experimental.EventsExecutor`` (rclpy 7.x wheels of
Jazzy, and later distributions) dispatches from C++ at about a tenth of that.

Its ``spin()`` holds the GIL while it waits in this rclpy build (measured: other Python
threads of the process never ran again, and neither did signal handlers), so it is only
ever spun with ``spin_once(timeout)``, which waits with the GIL released, in
:func:`spin_until_shutdown`. One thread dispatches every callback, in arrival order.
"""

from typing import Optional

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

#: longest wait of one spin_once: how soon a shutdown or a signal is seen
SPIN_PERIOD_S = 0.05


def make_executor(context: Optional[Context] = None):
    """Return the C++ events executor if this rclpy has it, else a SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def spin_until_shutdown(executor, context: Optional[Context] = None) -> None:
    """
    Dispatch callbacks until the context shuts down.

    Returns normally on shutdown: an ExternalShutdownException raised by a wait that the
    shutdown interrupted is the normal way out here, not an error.
    """
    context = context or rclpy.get_default_context()
    try:
        while context.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except ExternalShutdownException:
        pass
