"""pytest configuration of the test suite.  Shared helpers are in ``tests/helpers.py``."""

# Transitional: tests/test_ingest.py, tests/test_ingest_properties.py, tests/test_schema.py and
# tests/test_model_error.py still import these from conftest; remove once they import helpers.
from helpers import HEADER, SHARED_REAL, make_log, real_log, row  # noqa: F401
