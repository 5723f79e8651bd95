"""Standard ament flake8 check over the package and its tests."""

from ament_flake8.main import main_with_errors
import pytest

LINTED_PATHS = ['setup.py', 'zmp_lqr_ros', 'test', 'launch']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=LINTED_PATHS)
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
