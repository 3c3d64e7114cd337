"""Runner of the EXT_scml conformance suite (cases as data in ``conformance/``)."""
__version__ = "0.1.0"
