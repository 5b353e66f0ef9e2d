"""Simulated domains for CST."""
