"""
Test session setup: a private ROS domain and localhost-only discovery.

Set before anything imports rclpy or starts a node subprocess, so that two
test sessions on one machine (or a developer's nodes) never see each other.
"""

import os

# Always a domain of the session's own (an inherited ROS_DOMAIN_ID would put the tests
# on a developer's running system); ZMP_LQR_TEST_DOMAIN_ID picks one explicitly.
os.environ['ROS_DOMAIN_ID'] = os.environ.get('ZMP_LQR_TEST_DOMAIN_ID',
                                             str(1 + os.getpid() % 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('MPLBACKEND', 'Agg')


def pytest_configure(config):
    """Register the markers the ament linter tests use."""
    for marker in ('flake8', 'pep257', 'linter', 'ros', 'sim', 'slow'):
        config.addinivalue_line('markers', marker)
