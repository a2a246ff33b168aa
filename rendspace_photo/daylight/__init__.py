"""Natural light: sun position (paper §6). Sky models and steering arrive with the daylight issue."""
from .sun import (Site, SunPosition, angles_from_direction, direction_from_angles, parse_time,
                  sun_position)

__all__ = ["Site", "SunPosition", "sun_position", "parse_time", "direction_from_angles",
           "angles_from_direction"]
