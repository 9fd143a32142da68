"""Code the tests share: recordings, scenes and harnesses built with known content.

Imported as ``helpers.<module>`` (pytest's ``pythonpath`` holds ``tests/``); pytest fixtures
that several folders use live in ``tests/conftest.py``.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the checkout
