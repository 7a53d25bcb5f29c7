"""The Alembic environment (env.py) and revisions (versions/) of the study database — the one copy.

At the top of the repository; the build carries it into the wheel as the package
``hcsf.store.migrations`` (setup.py), found with ``importlib.resources`` (``hcsf.store.migrate``).
"""
