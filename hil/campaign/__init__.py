"""Test campaigns: their files, the runner and the report."""
