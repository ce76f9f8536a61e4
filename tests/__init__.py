"""The test suite. A package, so that its modules import shared code as ``tests.helpers``, ``tests.strategies``
and ``tests.reference.*`` (pytest puts the repository root on ``sys.path`` for a package's tests)."""
