"""Fixtures of the sweep tests: the nominal rig comes from tests/conftest.py."""
