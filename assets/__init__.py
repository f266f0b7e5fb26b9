"""MJCF models shipped with khr3hv (data only; see mjcf/*/README.md)."""
