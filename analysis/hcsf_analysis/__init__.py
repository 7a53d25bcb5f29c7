"""Offline analysis of HCSF study exports: metrics, statistics, figures and tables."""

__version__ = "0.1.0"
