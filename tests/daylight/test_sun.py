"""Sun position: the NREL SPA worked example, direction conventions, edges and bad input."""
import json
from datetime import datetime, timedelta, timezone

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rendspace_photo.daylight import (Site, angles_from_direction, direction_from_angles,
                                      parse_time, sun_position)
from rendspace_photo.errors import InputError
from tests.helpers import assert_clean_error

ANGLE_TOL = 1e-3  # [°] the tolerance on the SPA worked example

SPA_SITE = Site(latitude=39.742476, longitude=-105.1786, elevation=1830.14, pressure=820,
                temperature=11)
SPA_TIME = "2003-10-17T12:30:30-07:00"


def test_spa_worked_example():
    """Reda & Andreas (2004), table A5.1: topocentric zenith 50.11162°, azimuth 194.34024°."""
    p = sun_position(SPA_TIME, SPA_SITE, delta_t=67.0)
    assert abs(p.zenith[0] - 50.11162) < ANGLE_TOL
    assert abs(p.azimuth[0] - 194.34024) < ANGLE_TOL
    assert p.zenith_geometric[0] > p.zenith[0]          # refraction lifts the sun


def test_direction_frame():
    """x east, y north, z up; azimuth clockwise from north."""
    np.testing.assert_allclose(direction_from_angles(0, 123), [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(direction_from_angles(90, 0), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(direction_from_angles(90, 90), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(direction_from_angles(90, 180), [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(direction_from_angles(90, 270), [-1, 0, 0], atol=1e-15)


def test_zenith_and_horizon_edges_and_arccos_guard():
    z, a = angles_from_direction([0.0, 0.0, 1.0 + 1e-15])   # arccos of 1+ε
    assert z == 0.0 and np.isfinite(a)
    z, _ = angles_from_direction([1e-17, 0.0, 1.0])
    assert np.isfinite(z) and z < 1e-10
    z, a = angles_from_direction([1.0, 0.0, 0.0])           # horizon, east
    assert z == pytest.approx(90.0) and a == pytest.approx(90.0)
    z, _ = angles_from_direction([0.0, 0.0, -1.0])          # nadir
    assert z == pytest.approx(180.0)


@settings(max_examples=30, deadline=None)
@given(lat=st.floats(-89, 89), lon=st.floats(-180, 180), hours=st.floats(0, 24 * 365 * 3),
       offset=st.integers(-12, 14))
def test_directions_agree_with_pvlib_angles(lat, lon, hours, offset):
    import pandas as pd
    from pvlib.solarposition import spa_python

    tz = timezone(timedelta(hours=offset))
    t = (datetime(2024, 1, 1, tzinfo=timezone.utc) + timedelta(hours=hours)).astimezone(tz)
    site = Site(latitude=lat, longitude=lon)
    p = sun_position([t], site)
    ref = spa_python(pd.DatetimeIndex([pd.Timestamp(t)]), lat, lon, pressure=site.pressure_pa,
                     temperature=12.0, delta_t=None)   # ΔT from the date, as sun_position
    assert abs(p.zenith[0] - ref["apparent_zenith"].iloc[0]) < 1e-9
    zen, az = angles_from_direction(p.direction[0])
    assert abs(zen - p.zenith[0]) < 1e-9
    if 1e-6 < p.zenith[0] < 180 - 1e-6:
        assert abs((az - p.azimuth[0] + 180) % 360 - 180) < 1e-8
    np.testing.assert_allclose(np.linalg.norm(p.direction, axis=1), 1.0, rtol=1e-15)


def test_vectorised_and_timezones_agree():
    a = sun_position(["2026-06-21T09:00:00+02:00", "2026-06-21T07:00:00Z"],
                     Site(latitude=48.85, longitude=2.35))
    np.testing.assert_array_equal(a.direction[0], a.direction[1])   # the same instant
    assert a.direction.shape == (2, 3)


@pytest.mark.parametrize("text", ["2026-06-21T09:00:00", "2026-06-21", "noon", "2026-13-01T00:00Z"])
def test_naive_or_bad_times_rejected(text):
    with pytest.raises(InputError):
        parse_time(text)


def test_years_beyond_the_delta_t_model_are_refused():
    """pvlib's ΔT model covers −1999…3000 (it warns and extrapolates beyond): refused without
    ΔT, and with ΔT beyond the SPA's own −2000…6000; its edge year still works."""
    site = Site(latitude=48.0, longitude=2.0)
    assert np.isfinite(sun_position("3000-06-21T12:00Z", site).zenith).all()
    with pytest.raises(InputError, match=r"-1999…3000 whose ΔT is modelled: give delta_t"):
        sun_position(["2026-06-21T12:00Z", "3001-06-21T12:00Z"], site)
    assert np.isfinite(sun_position("5000-06-21T12:00Z", site, delta_t=7000.0).zenith).all()
    with pytest.raises(InputError, match="the SPA is valid for"):
        sun_position("6001-06-21T12:00Z", site, delta_t=7000.0)


@pytest.mark.parametrize("kw", [{"latitude": 91, "longitude": 0}, {"latitude": 0, "longitude": 400},
                                {"latitude": float("nan"), "longitude": 0},
                                {"latitude": 0, "longitude": 0, "pressure": -5}])
def test_bad_sites(kw):
    with pytest.raises(InputError):
        Site(**kw)


def test_cli_sun(cli):
    res = cli("sun", "--lat", "39.742476", "--lon", "-105.1786", "--time", SPA_TIME,
              "--elevation", "1830.14", "--pressure", "820", "--temperature", "11", "--json")
    assert res.code == 0, res.err
    obj = json.loads(res.out)
    assert set(obj) >= {"zenith", "azimuth", "direction", "time"}
    assert abs(obj["zenith"] - 50.11162) < ANGLE_TOL
    res = cli("sun", "--lat", "10", "--lon", "10", "--time", "2026-01-01T00:00Z",
              "--time", "2026-01-01T12:00Z", "--json")
    assert len(json.loads(res.out)["positions"]) == 2
    assert "below the horizon" in cli("sun", "--lat", "10", "--lon", "10", "--time",
                                      "2026-01-01T00:00Z").out


@pytest.mark.parametrize("argv,needle", [
    (["--lat", "10", "--lon", "10", "--time", "2026-01-01T12:00"], "UTC offset"),
    (["--lat", "100", "--lon", "10", "--time", "2026-01-01T12:00Z"], "latitude"),
    (["--lon", "10", "--time", "2026-01-01T12:00Z"], "--lat"),
    (["--lat", "x", "--lon", "10", "--time", "2026-01-01T12:00Z"], "--lat"),
])
def test_cli_sun_bad_input(cli, argv, needle):
    assert_clean_error(cli("sun", *argv), contains=needle)
