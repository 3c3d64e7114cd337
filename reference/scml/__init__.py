"""Reference implementation of EXT_scml: fitting, models, encoding and decoding.

Data flows one way: acquisition -> fit -> models -> glTF encode -> file ->
glTF decode -> models -> relight/maps.
"""
__version__ = "0.1.0"
