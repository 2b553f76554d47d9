"""Test doubles and scripted clients for tests and benchmarks (not part of the shipped packages)."""
