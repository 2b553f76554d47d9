"""Test support: FMU drivers, C-library bindings and reference implementations the tests share (no tests)."""
