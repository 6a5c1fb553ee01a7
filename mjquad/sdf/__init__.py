"""Signed distance fields: analytic primitives, grid bake (primitives and meshes), and queries."""

from mjquad.sdf.grid import SDFFileError, SDFGrid, sdf_value, sdf_value_and_gradient

__all__ = ["SDFFileError", "SDFGrid", "sdf_value", "sdf_value_and_gradient"]
