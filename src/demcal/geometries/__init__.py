"""One module per test geometry; importing this package registers them all."""
from .base import COMMON_CONDITIONS, GEOMETRIES, Condition, Geometry, Observable, ResponseError, register
from . import angle_of_repose, drop_test, inclined_plane, shear, three_point_bending, triaxial, uniaxial_compression  # noqa: F401,E501 (direct_tension is in uniaxial_compression)

__all__ = ["COMMON_CONDITIONS", "GEOMETRIES", "Condition", "Geometry", "Observable", "ResponseError", "register"]
