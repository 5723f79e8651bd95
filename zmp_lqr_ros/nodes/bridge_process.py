"""
The ``atlas_bridge`` process: the simulation loop in the main thread, the executor in another.

:func:`run_bridge` is the body of ``atlas_bridge``'s ``main``: it sets the
GIL switch interval, installs its own SIGINT / SIGTERM handlers (which stop
the loop), spins a SingleThreadedExecutor in a daemon thread, runs the
node's loop, and shuts the executor, the node, PyBullet and rclpy down in
that order (rclpy's own signal handler is not used, so nothing is published
on a context being torn down).
"""

import signal
import sys
import threading
from typing import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from zmp_lqr_ros.robot.pybullet_check import PyBulletMissing

#: Python's GIL switch interval in the bridge process (default 5 ms)
GIL_SWITCH_INTERVAL_S = 0.0002


def run_bridge(make_node: Callable[[], object], args=None, name: str = 'atlas_bridge') -> int:
    """
    Run a bridge node made by ``make_node`` until SIGINT / SIGTERM; return the exit code.

    The node provides ``run()`` (the loop, returns once stopped), ``stop()``
    (from any thread) and ``backend.close()``.  Exit code 1 when it cannot
    start (bad parameters, no PyBullet), logged as ``cannot start``.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    # The simulation loop keeps the GIL busy; each time the executor thread gives the GIL
    # up in a C call (wait, take) it waits up to one switch interval to get it back. With
    # Python's 5 ms default the plans reached the QP walk's controller up to 274-488 ms
    # after a contact change, against 28-54 ms at 0.2 ms (doc/bridge.md, GIL switch interval).
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    node = None
    executor = None
    spin_thread = None
    stop_requested = threading.Event()
    code = 0

    def on_signal(signum, frame):
        stop_requested.set()
        if node is not None:
            node.stop()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = make_node()
        if stop_requested.is_set():
            node.stop()
        # not the events executor: at the bridge's low message rates it saves little, and
        # it was measured to leave latched plan messages untaken (doc/bridge.md#executors)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin_thread = threading.Thread(target=_spin, args=(executor,), daemon=True)
        spin_thread.start()
        node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException, PyBulletMissing) as err:  # bad parameters, no sim
        rclpy.logging.get_logger(name).error(f'cannot start: {err}')
        code = 1
    finally:
        if node is not None:
            node.stop()
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if spin_thread is not None:
            spin_thread.join(timeout=2.0)
        if node is not None:
            try:
                node.backend.close()
            except Exception:  # noqa: B902 - best effort at exit
                pass
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def _spin(executor) -> None:
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: B902 - executor stopping during shutdown
        if rclpy.ok():
            raise
