"""Navigation: fuse the vehicle's noisy sensors into the state controllers and the envelope act on."""

from hil.navigation.ekf import NavigationFilter, NavNoise

__all__ = ["NavNoise", "NavigationFilter"]
