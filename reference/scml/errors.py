"""Exceptions and warnings of the reference package."""


class ScmlError(Exception):
    """A problem with the user's input, reported as one line without a traceback."""


class AcquisitionError(ScmlError):
    """An acquisition (light file, image folder) that cannot be read as given."""


class FitError(ScmlError):
    """A model that cannot be fitted to the given lights (too few, degenerate)."""


class ScmlWarning(UserWarning):
    """Something was repaired or is doubtful, and the user should know."""
