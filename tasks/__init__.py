"""Thin Prefect tasks over the pure functions of :mod:`codesign_core` (caching, retries, persistence)."""
