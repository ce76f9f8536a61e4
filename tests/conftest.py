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
"""

from __future__ import annotations

import os

from hypothesis import settings

from tests.strategies import CI_MAX_EXAMPLES

settings.register_profile("ci", max_examples=CI_MAX_EXAMPLES, deadline=None, print_blob=True)
settings.register_profile("thorough", max_examples=10 * CI_MAX_EXAMPLES, deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))  # --hypothesis-profile, if given, is loaded after
