"""HCSF Study: run the human-centered safety filter user study end to end."""

__version__ = "0.1.0"
