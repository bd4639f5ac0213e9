"""pytest configuration of the test suite.  Shared helpers are in ``tests/helpers.py``."""

