import warnings

import pytest


@pytest.fixture(autouse=True)
def _quiet_drake_deprecations():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        yield
