"""Shared pytest configuration: Hypothesis profiles and the ``slow`` marker.

How to run the suite::

    python -m pytest -q                                  # everything: what CI runs (.ci/run), ci profile
    python -m pytest -q -m "not slow"                    # the fast local loop: no training, no wheel build
    python -m pytest -q -m slow                          # only the slow ones
    python -m pytest -q --hypothesis-profile=thorough    # ten times the property-test examples
    HYPOTHESIS_PROFILE=thorough python -m pytest -q      # the same, chosen by environment variable

Hypothesis profiles (the command-line flag wins over the environment variable;
neither set: ``ci``):

* ``ci``: ``max_examples=100`` (Hypothesis' default), no deadline (shared CI
  machines are slow and uneven; a deadline would flake), and the failing
  example's reproduction blob printed.
* ``thorough``: ``max_examples=1000``, no deadline; for a night run or
  before a release.

An explicit ``@settings(max_examples=...)`` would beat every profile, so the
property tests write their count through :func:`tests.strategies.examples`:
the number in the source is the ``ci`` count, and other profiles scale it by
their ``max_examples`` relative to ``ci``'s (``thorough``: ten times).

``slow`` marks the tests that train a model for a few seconds or need a module
fixture that does (``test_paper_dqn.py``, ``test_rl.py``), and the one that builds
the wheel in a subprocess (``test_packaging.py``). CI still runs them (the full
suite); ``-m "not slow"`` leaves them out of a local loop. Shared helpers live in
``tests/helpers.py`` and ``tests/strategies.py``, naive reference
implementations in ``tests/reference/``.

Shared fixtures: ``tiny_scenario`` (a 2-AMR scenario on the tiny map of
``tests.helpers.TINY_ROWS``, made once per module) and ``tiny`` (the same,
registered for one test only). A module names its map with ``TINY_NAME``
(default ``"tiny"``: the id ``tinyA2-v0``), which its derived seeds follow.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

from tests.strategies import CI_MAX_EXAMPLES

settings.register_profile("ci", max_examples=CI_MAX_EXAMPLES, deadline=None, print_blob=True)
settings.register_profile("thorough", max_examples=10 * CI_MAX_EXAMPLES, deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))  # --hypothesis-profile, if given, is loaded after


@pytest.fixture(scope="module")
def tiny_scenario(request, tmp_path_factory):
    """A 2-AMR scenario on the tiny map (``<TINY_NAME>A2-v0``), made once per module and not registered.

    The map is ``tests.helpers.TINY_ROWS`` named by the module's ``TINY_NAME`` (default ``"tiny"``), so each
    module keeps its own scenario id and derived seeds.
    """
    from tests.helpers import TINY_ROWS, map_text
    from warehouse_marl.core import scenarios as scenarios_mod  # here, not at the top: collection stays light

    name = getattr(request.module, "TINY_NAME", "tiny")
    source = f"tests/{request.path.name}"
    path = tmp_path_factory.mktemp("map") / f"{name}.txt"
    path.write_text(map_text(*TINY_ROWS, name=name, source=source, notes="a tiny map for fast tests"))
    return scenarios_mod.custom_scenario(path, 2)


@pytest.fixture
def tiny(tiny_scenario, monkeypatch):
    """The tiny scenario, registered for this test only (so names resolve and the map sha256 check applies)."""
    from warehouse_marl.core import scenarios as scenarios_mod

    monkeypatch.setitem(scenarios_mod._SCENARIOS, tiny_scenario.id, tiny_scenario)
    return tiny_scenario
