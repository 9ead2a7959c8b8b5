"""Every test starts without the release solves an earlier test left (impactctl.skills.toss_release keeps IPOPT
results by their inputs' bytes: a test that counts or replaces toss_nlp.solve must see its own solves)."""

import sys

import pytest


@pytest.fixture(autouse=True)
def _no_kept_release_solves():
    release = sys.modules.get("impactctl.skills.toss_release")
    if release is not None:
        release.forget_solves()
    yield
