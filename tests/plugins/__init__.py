"""Followers for the tests, importable by the guidance subprocess as ``tests.plugins.<module>:<Class>``
(its working directory is the repository root)."""
