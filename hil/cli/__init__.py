"""The operator CLI (click); importing this package is instant (the entry point installs the stop-
signal handlers first)."""
