"""Tests of the simulated domains."""
