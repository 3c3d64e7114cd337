"""Fitters: one module per method, each a function from an acquisition to a model."""
from .bilinear import fit_bilinear
from .linear import fit_hsh, fit_ptm
from .photometric_stereo import fit_lambertian
from .rbf import fit_rbf

__all__ = ["fit_ptm", "fit_hsh", "fit_lambertian", "fit_rbf", "fit_bilinear"]
