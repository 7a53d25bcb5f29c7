"""The build's one mapping beyond pyproject.toml: the code under platform/ and analysis/, and
the two folders at the top of the repository that are the one copy of what they hold,
carried into the wheel as packages of `hcsf` (read with importlib.resources):

    study_protocol/          -> hcsf.study_protocol      (the study as data, TOML)
    migrations/              -> hcsf.store.migrations    (Alembic's env.py and versions/)

Nothing is copied in the tree; an editable install maps the same packages to the same folders.
Everything else about the distribution is in pyproject.toml.
"""

from setuptools import find_packages, setup

SOURCE_ROOTS = ("platform", "analysis")
MAPPED = {
    "hcsf.study_protocol": "study_protocol",
    "hcsf.store.migrations": "migrations",
    "hcsf.store.migrations.versions": "migrations/versions",
}

code = {pkg: root for root in SOURCE_ROOTS for pkg in find_packages(root)}
setup(
    packages=[*code, *MAPPED],
    package_dir={
        **{pkg: f"{root}/{pkg.replace('.', '/')}" for pkg, root in code.items()},
        **MAPPED,
    },
)
