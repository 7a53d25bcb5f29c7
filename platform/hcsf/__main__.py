"""`python -m hcsf`: the same as the `hcsf` console script."""

from hcsf.cli.app import entry

entry()
