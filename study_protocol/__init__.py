"""The study as data (TOML): sessions, conditions, questionnaire, skill scale — the one copy.

At the top of the repository; the build carries it into the wheel as the package
``hcsf.study_protocol`` (setup.py), read with ``importlib.resources`` (``hcsf.protocol``).
"""
