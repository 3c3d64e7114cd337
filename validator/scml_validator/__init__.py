"""Independent validator for EXT_scml files.

It depends on the JSON Schemas of ``schemas/`` and well-kept libraries only,
never on the reference encoder, so that one shared bug cannot hide in both.
"""
__version__ = "0.1.0"

from .report import Options  # noqa: E402
from .validate import validate_file  # noqa: E402

__all__ = ["validate_file", "Options", "__version__"]
