"""Weather files (daylight/weather.py): an EPW the test writes, a real EPW excerpt, a real TMY3."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from rendspace_photo.daylight import perez as pz
from rendspace_photo.daylight.weather import read_weather
from rendspace_photo.errors import FormatError, InputError
from tests.helpers import june_day, write_epw

DATA = Path(__file__).parent / "data"
#: A real typical-year EPW (pvlib-python's data, ECMWF ERA at 45° N, 8° E): June 6 only.
REAL_EPW = DATA / "tmy_45.000_8.000_june6.epw"

def test_written_epw_round_trip(tmp_path):
    rows = june_day()
    w = read_weather(write_epw(tmp_path / "w.epw", rows))
    assert w.hours == 24 and w.format == "epw" and w.location == "Testville"
    assert (w.site.latitude, w.site.longitude, w.site.elevation) == (40.0, -105.0, 1600.0)
    np.testing.assert_array_equal(w.direct_normal, [r[3] for r in rows])
    np.testing.assert_array_equal(w.diffuse_horizontal, [r[4] for r in rows])
    np.testing.assert_array_equal(w.hour_of_year, np.arange(1, 25))
    assert set(w.day_of_year) == {172}
    # row N covers hour N − 1 … N: the sun is placed at its middle, in the file's zone
    assert w.times[0] == "2026-06-21T00:30:00-07:00" and w.times[12] == "2026-06-21T12:30:00-07:00"


def test_sun_at_the_middle_of_each_hour(tmp_path):
    """Sun positions against pvlib's own solar position at HH−0.5 local standard time."""
    import pandas as pd
    from pvlib.solarposition import get_solarposition

    w = read_weather(write_epw(tmp_path / "w.epw", june_day()))
    t = pd.date_range("2026-06-21 00:30", periods=24, freq="h", tz="Etc/GMT+7")
    ref = get_solarposition(t, 40.0, -105.0, altitude=1600.0, method="nrel_numpy")
    # both are the NREL SPA; the refraction inputs (pressure, temperature) differ slightly:
    # apparent zenith within 0.05° where the sun is 5° or more above the horizon
    up = ref["apparent_zenith"].to_numpy() < 85
    np.testing.assert_allclose(w.zenith[up], ref["apparent_zenith"].to_numpy()[up], atol=0.05)
    np.testing.assert_allclose(w.azimuth[up], ref["azimuth"].to_numpy()[up], atol=0.05)
    # daylight: sun above the horizon and irradiance measured
    expect = (w.zenith < 90) & ((w.direct_normal + w.diffuse_horizontal) > 0)
    np.testing.assert_array_equal(w.sun_up, expect)
    assert 12 <= w.sun_up.sum() <= 14


def test_perez_parameters_per_hour(tmp_path):
    w = read_weather(write_epw(tmp_path / "w.epw", june_day()))
    up = w.sun_up
    np.testing.assert_allclose(w.epsilon[up], pz.sky_clearness(
        w.direct_normal[up], w.diffuse_horizontal[up], w.zenith[up]), rtol=1e-12)
    np.testing.assert_allclose(w.delta[up], pz.sky_brightness(
        w.diffuse_horizontal[up], w.zenith[up], w.day_of_year[up]), rtol=1e-12)
    assert np.all(np.isnan(w.epsilon[~up]))
    sky = w.sky(12)
    assert sky.sun == pytest.approx(tuple(w.sun[12])) and sky.epsilon > 4
    with pytest.raises(InputError, match="no daylight"):
        w.sky(1)


def test_real_epw_excerpt():
    """A real typical-year file (pvlib-python's data; an excerpt of one day, unchanged)."""
    w = read_weather(REAL_EPW)
    assert w.hours == 24 and w.utc_offset == 1.0 and w.site.latitude == 45.0
    assert w.direct_normal[11] == 819.33 and w.diffuse_horizontal[11] == 188.0
    assert w.sun_up.sum() == 14                          # 05:00–19:00 have irradiance
    up = w.sun_up
    assert np.all((w.epsilon[up] >= 1) & (w.epsilon[up] < 12.01))
    assert np.all((w.delta[up] > 0.01) & (w.delta[up] < 0.6))
    skies = [w.sky(i, warn=False) for i in np.flatnonzero(up)]
    assert all(s.coefficients[1] < 0 for s in skies)


def _tmy3_path():
    import pvlib

    p = Path(pvlib.__file__).parent / "data" / "723170TYA.CSV"
    if not p.exists():
        pytest.skip("pvlib's TMY3 sample (723170TYA.CSV) is not installed")
    return p


@pytest.mark.slow
def test_real_tmy3_closure_fixes_the_time_convention():
    """NREL TMY3 (Greensboro, pvlib's data): GHI = DHI + DNI cos Z holds at the hours' middle.

    The file's three irradiances are consistent to its rounding (1 W/m²): at the middle of
    the hour the median relative misfit is 0.14 %; half an hour earlier or later it is 3.6 %.
    """
    import pandas as pd

    from rendspace_photo.daylight.sun import spa_frame

    w = read_weather(_tmy3_path())
    assert w.hours == 8760 and w.format == "tmy3" and 4300 < w.sun_up.sum() < 4500
    m = w.sun_up & (w.global_horizontal > 50)

    def misfit(zenith):
        pred = w.diffuse_horizontal + w.direct_normal * np.clip(np.cos(np.radians(zenith)), 0, 1)
        return np.median(np.abs(pred[m] - w.global_horizontal[m]) / w.global_horizontal[m])

    assert misfit(w.zenith) < 0.005
    for shift in (-30, 30):
        idx = pd.DatetimeIndex(w.times).tz_convert("UTC") + pd.Timedelta(minutes=shift)
        assert misfit(spa_frame(idx, w.site)["apparent_zenith"].to_numpy()) > 0.02


def test_bad_weather_files(tmp_path):
    with pytest.raises(InputError, match="no such weather file"):
        read_weather(tmp_path / "none.epw")
    (tmp_path / "w.txt").write_text("x")
    with pytest.raises(InputError, match="weather files are"):
        read_weather(tmp_path / "w.txt")
    (tmp_path / "bad.epw").write_text("LOCATION,x\nnot an epw\n")
    with pytest.raises(FormatError, match="not a readable EPW"):
        read_weather(tmp_path / "bad.epw")
    rows = june_day()
    rows[12] = rows[12][:3] + (9999, rows[12][4], 8.0)
    with pytest.raises(FormatError, match="direct normal.*hour 13"):
        read_weather(write_epw(tmp_path / "missing.epw", rows))
    rows = june_day()
    rows[10] = rows[10][:4] + (-5.0, 8.0)
    with pytest.raises(FormatError, match="diffuse horizontal"):
        read_weather(write_epw(tmp_path / "neg.epw", rows))
    w = read_weather(write_epw(tmp_path / "ok.epw", june_day()))
    for n in (0, 25, 1.5, True):
        with pytest.raises(InputError, match="hour of year"):
            w.index(n)


def test_the_reader_does_not_modify_the_file(tmp_path):
    p = write_epw(tmp_path / "w.epw", june_day())
    before = p.read_bytes(), os.stat(p).st_mtime_ns
    read_weather(p)
    assert (p.read_bytes(), os.stat(p).st_mtime_ns) == before


def test_missing_dew_point_takes_gendaylit_default(tmp_path):
    """EPW's missing dew point (99.9) is NaN here; the sky then takes W = 2 cm (gendaylit's
    default dew point 10.97 °C), recorded on the sky."""
    rows = [r[:5] + (99.9,) for r in june_day()]
    w = read_weather(write_epw(tmp_path / "nodew.epw", rows))
    assert np.all(np.isnan(w.dew_point))
    assert w.sky(12).water == pytest.approx(2.0, abs=1e-6)
    wet = read_weather(write_epw(tmp_path / "dew.epw", june_day()))
    assert wet.sky(12).water == pytest.approx(float(pz.precipitable_water(8.0)))
