"""Standard ament pep257 docstring check."""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=['zmp_lqr_ros', 'test', 'launch', 'setup.py'])
    assert rc == 0, 'Found code style errors / warnings'
