"""Shared files resolve to the running code's own copy; a missing one names where it looked."""
import pytest

from vsa_shared.paths import SOURCE_ROOT, resolve


def test_package_uri_resolves_to_this_checkout_first():
    assert resolve('package://vsa_control/urdf/two_link_arm.urdf') == SOURCE_ROOT / 'urdf' / 'two_link_arm.urdf'
    assert resolve('config/paper_case1.yaml') == (SOURCE_ROOT / 'config' / 'paper_case1.yaml').resolve()


def test_missing_file_names_every_place_looked_in():
    with pytest.raises(FileNotFoundError, match='looked in: .*urdf/none.urdf'):
        resolve('package://vsa_control/urdf/none.urdf')
