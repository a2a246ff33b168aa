"""Natural light (paper §6): sun position, sky models, steering of any order, eq. 11 relighting."""
from .plan import CapturePlan, plan_captures
from .relight import DaylightWeights, daylight_weights
from .sky import CIE_SKIES, SKY_NAMES, SkyModel, get_sky
from .sun import (Site, SunPosition, angles_from_direction, direction_from_angles, parse_time,
                  sun_position)
from .zonal import l3_series, zonal_weights

__all__ = ["daylight_weights", "DaylightWeights", "SkyModel", "get_sky", "SKY_NAMES", "CIE_SKIES",
           "Site", "SunPosition", "sun_position", "parse_time", "direction_from_angles",
           "angles_from_direction", "plan_captures", "CapturePlan", "l3_series", "zonal_weights"]
