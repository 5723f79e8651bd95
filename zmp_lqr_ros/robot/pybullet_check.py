"""
Tell clearly, when PyBullet cannot be imported, what is missing and how to get it.

PyPI has PyBullet wheels for CPython up to 3.11 only; on Python 3.12 (Ubuntu
24.04, ROS 2 Jazzy's platform) and later, pip builds it from the source
distribution, which needs a C++ compiler and the Python headers. The demo and
the bridge show :func:`missing_message` instead of a traceback.
"""

import importlib.util
import sys
from typing import Optional


class PyBulletMissing(RuntimeError):
    """PyBullet cannot be imported; the message says what to install."""


def missing_message(reason: str) -> str:
    """Return the explanation shown when ``import pybullet`` fails for ``reason``."""
    version = '%d.%d' % tuple(sys.version_info[:2])
    text = (f'PyBullet, the simulator, cannot be imported ({reason}). '
            f"Install it into this Python ({sys.executable}): "
            f"'{sys.executable} -m pip install pybullet' "
            "(or 'pip install -e .[sim]' in the package; 'make demo' does it).")
    if sys.version_info >= (3, 12):
        text += (f' PyPI has no PyBullet wheel for Python {version}, so pip compiles it from'
                 ' its 80 MB source archive: that needs a C++ compiler and the Python'
                 f' headers (Debian/Ubuntu: sudo apt install g++ python{version}-dev) and'
                 ' takes about 10 CPU-minutes (doc/demo.md, "Python 3.12 and PyBullet").')
    return text + ' Without PyBullet, zmp-lqr-demo --plan-only still works.'


def pybullet_problem() -> Optional[str]:
    """Return the explanation if PyBullet is not installed, else None (nothing imported)."""
    try:
        found = importlib.util.find_spec('pybullet') is not None
    except (ImportError, ValueError):
        found = False
    return None if found else missing_message("No module named 'pybullet'")


def require_pybullet():
    """Import and return the pybullet module, or raise PyBulletMissing explaining why not."""
    try:
        import pybullet
    except ImportError as err:
        raise PyBulletMissing(missing_message(str(err))) from None
    return pybullet
