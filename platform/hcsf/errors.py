"""The one exception type every user-facing error derives from."""


class HcsfError(Exception):
    """An error the CLI reports as one line and exit code 2."""
