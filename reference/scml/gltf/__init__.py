"""EXT_scml files: encode models and maps into glTF 2.0, decode them back."""
from .decode import DecodedFile, read_file
from .encode import MapData, ViewContent, write_file

__all__ = ["MapData", "ViewContent", "write_file", "read_file", "DecodedFile"]
