"""Shared test helpers (not fixtures: those live in conftest.py): tolerances, file snapshots,
the CLI error contract, EXR/PNG/video writers, the mixer's HTTP client and the analytic daylight
scene. Tests import from here, never from each other."""
from __future__ import annotations

import hashlib
import http.client
import json
import tracemalloc
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

from rendspace_photo import LightInfo, RenderingSpace
from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere, make_sky_scene

#: One tolerance per kind of check.
RTOL_FLOAT32_SUM = 1e-5      # float32 weighted sums of ≤ 16 lights vs float64
RTOL_RENDER = 1e-5           # sum of single-light renders vs the single-pass all-on render
HALF_REL = 2.0 ** -11        # half-float storage rounding (relative, normal range)



def traced_peak(fn):
    """``(fn(), peak)``: the result and the peak of the allocations traced while it ran
    (tracemalloc: numpy's buffers and Python objects; C++ libraries' own are not seen)."""
    tracemalloc.start()
    try:
        out = fn()
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def snapshot(root) -> dict:
    """Every file under ``root`` with its sha256: equal snapshots mean nothing written or
    changed."""
    return {str(p.relative_to(root)): sha(p) for p in sorted(Path(root).rglob("*")) if p.is_file()}


def assert_untouched(root, before: dict) -> None:
    """No file created, removed or changed under ``root`` since ``before``, no partial file."""
    after = snapshot(root)
    assert not [p for p in after if ".partial" in p], after
    assert after == before, (sorted(set(after) ^ set(before)), "files created, removed or changed")


class CliResult:
    def __init__(self, code, out, err):
        self.code, self.out, self.err = code, out, err


def assert_clean_error(res, *, contains: str | None = None):
    """The error contract: exit 2, one line 'error: …' on stderr, no traceback."""
    assert res.code == 2, (res.code, res.err)
    lines = [ln for ln in res.err.splitlines() if ln.strip()]
    assert len(lines) == 1, res.err
    assert lines[0].startswith("error: "), res.err
    assert "Traceback" not in res.err
    if contains is not None:
        assert contains.lower() in lines[0].lower(), lines[0]


def read_pixels(path):
    """Pixels (H, W, C) in the file's own type, and the format, channels and attributes."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        spec = inp.spec()
        data = inp.read_image(0, 0, 0, spec.nchannels, spec.format)
        info = {"format": str(spec.format), "channels": list(spec.channelnames),
                "attrs": {a.name: a.value for a in spec.extra_attribs}}
    finally:
        inp.close()
    return np.asarray(data).reshape(spec.height, spec.width, spec.nchannels), info


def write_exr(path, img, *, channels=None, pixel="float"):
    """Write an (H, W, C) float image as a plain EXR (test inputs)."""
    import OpenImageIO as oiio

    img = np.asarray(img, np.float32)
    H, W, C = img.shape
    spec = oiio.ImageSpec(W, H, C, oiio.HALF if pixel == "half" else oiio.FLOAT)
    if channels is not None:
        spec.channelnames = tuple(channels)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(img)
    out.close()
    return Path(path)


def write_png(path, code):
    import OpenImageIO as oiio

    code = np.ascontiguousarray(code, dtype=np.uint8)
    if code.ndim == 2:
        code = code[:, :, None]
    h, w, c = code.shape
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h, c, oiio.UINT8))
    buf.set_pixels(oiio.ROI(0, w, 0, h), code)
    assert buf.write(str(path))
    return Path(path)


def write_video(path, codes, *, fourcc="mp4v", fps=10.0):
    """Frames (F, H, W, 3) of RGB uint8 codes as a video; None where this OpenCV cannot write it."""
    import cv2

    codes = np.asarray(codes, np.uint8)
    h, w = codes.shape[1:3]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), float(fps), (w, h))
    if not out.isOpened():
        return None
    for c in codes:
        out.write(np.ascontiguousarray(c[:, :, ::-1]))  # OpenCV wants BGR
    out.release()
    return Path(path)


def failing_ffmpeg(monkeypatch):
    """Make io.video's FFmpeg exit at once with its own message (an option it does not know)."""
    from rendspace_photo.io import video

    real = video.ffmpeg_command

    def cmd(tmp, **kw):
        c = real(tmp, **kw)
        return c[:1] + ["-no-such-option"] + c[1:]
    monkeypatch.setattr(video, "ffmpeg_command", cmd)


def request(url, method, path, body=None, *, headers=None, raw=None):
    u = urlsplit(url)
    c = http.client.HTTPConnection(u.hostname, u.port, timeout=30)
    h = {"Content-Type": "application/json"} if body is not None or raw is not None else {}
    h.update(headers or {})
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    c.request(method, path, body=data, headers=h)
    r = c.getresponse()
    out = r.status, dict(r.getheaders()), r.read()
    c.close()
    return out


def held_out_suns():
    """Test suns for steering on the dome: a mirrored 40-point Fibonacci spiral (not the
    capture spiral), above 6° altitude."""
    d = fibonacci_hemisphere(40) @ np.diag([1.0, -1.0, 1.0])
    return d[d[:, 2] > np.sin(np.radians(6))]


def rel_rms(a, b):
    """Relative RMS error of each image of ``a`` against ``b`` (first axis: images)."""
    a, b = a.reshape(len(a), -1), b.reshape(len(b), -1)
    return np.sqrt(((a - b) ** 2).mean(axis=1)) / np.sqrt((b ** 2).mean(axis=1))


# --- the analytic daylight scene (paper §6) ---------------------------------------------------
def fib(n):
    """n points on the upper hemisphere (Fibonacci spiral), a well-spread capture set."""
    return fibonacci_hemisphere(n)


def sky_scene(rng, n_px=400, n_dirs=1500):
    """Lambertian points with random normals and random occluders, lit by a sky dome."""
    sc = make_sky_scene(rng, n_px=n_px, n_dirs=n_dirs)
    return sc.u, sc.transport


def render_polynomial_sky(u, transport, s, coeffs):
    """Images for sun directions s (T, 3) under L(u; s) = L2(u) · Σ_k c_k (u·s)^k."""
    L2 = 0.5 + u[:, 2]
    cos = u @ np.atleast_2d(s).T                                          # (dirs, T)
    L = L2[:, None] * sum(c * cos ** k for k, c in enumerate(coeffs))
    return (transport @ L).T                                              # (T, px)


def sun_capture_space(imgs, caps, extra=None):
    n = len(caps)
    B = imgs.reshape(n, 20, 20, 1).repeat(3, axis=3).astype(np.float32)
    lights = [LightInfo(kind="sun", direction=tuple(c)) for c in caps]
    names = [f"sun{i}" for i in range(n)]
    if extra is not None:
        B = np.concatenate([B, extra[None]])
        lights.append(LightInfo())
        names.append("lamp")
    return RenderingSpace(B, names, lights=lights)


def sky_images(u, T, dirs, sky):
    return np.stack([T @ sky.radiance(u, s) for s in dirs])


# --- weather files (EPW) and sky-patch sensors -----------------------------------------------
_HEADER = [
    "LOCATION,Testville,CO,USA,TEST,999999,{lat},{lon},{tz},{elev}",
    "DESIGN CONDITIONS,0",
    "TYPICAL/EXTREME PERIODS,0",
    "GROUND TEMPERATURES,0",
    "HOLIDAYS/DAYLIGHT SAVING,No,0,0,0",
    "COMMENTS 1,written by the rendspace tests",
    "COMMENTS 2,",
    "DATA PERIODS,1,1,Data,Sunday, 1/ 1,12/31",
]


def write_epw(path, rows, *, lat=40.0, lon=-105.0, tz=-7.0, elev=1600.0):
    """An EPW file: 8 header lines, then one line of 35 fields per ``(month, day, hour, dni,
    dhi, dew point)`` row (EnergyPlus Auxiliary Programs, "Weather Converter", data fields
    1–35; missing fields carry their documented "missing" codes)."""
    lines = [h.format(lat=lat, lon=lon, tz=tz, elev=elev) for h in _HEADER]
    for month, day, hour, dni, dhi, dew in rows:
        ghi = dhi + dni * 0.5
        fields = [2026, month, day, hour, 0, "?9?9?9?9E0?9?9?9?9?9?9?9?9?9?9?9?9?9?9?9*9*9?9?9?9",
                  20.0, dew, 50, 84000, 9999, 9999, 300, ghi, dni, dhi, 999999, 999999, 999999,
                  9999, 180, 2.0, 5, 5, 9999, 99999, 9, 999999999, 999, 0.999, 999, 99, 999,
                  999, 99]
        assert len(fields) == 35
        lines.append(",".join(str(f) for f in fields))
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def june_day(dni_noon=800.0, dhi_noon=100.0):
    """24 rows of June 21: irradiance between 06:00 and 19:00 local, a bell around noon."""
    rows = []
    for h in range(1, 25):
        f = max(0.0, np.cos((h - 12.5) / 7.0 * np.pi / 2))
        on = 6 < h <= 19
        rows.append((6, 21, h, round(dni_noon * f, 1) if on else 0.0,
                     round(dhi_noon * (0.3 + 0.7 * f), 1) if on else 0.0, 8.0))
    return rows


def year_rows(every=30, dni_noon=800.0, dhi_noon=100.0):
    """8,760 rows of a non-leap year: June 21's bell of irradiance on every ``every``-th day
    (from January 1st), no irradiance on the others (night by the weather file)."""
    import datetime

    day = june_day(dni_noon, dhi_noon)
    rows = []
    for k in range(365):
        d = datetime.date(2026, 1, 1) + datetime.timedelta(days=k)
        for (_, _, h, dni, dhi, dew) in day:
            on = k % every == 0
            rows.append((d.month, d.day, h, dni if on else 0.0, dhi if on else 0.0, dew))
    return rows


def sensor_space(subdivision="tregenza", lamp=False):
    """One horizontal sensor pixel: patch i's image is ``∫_{P_i} cos ζ dω`` (exact)."""
    from rendspace_photo.daylight.coefficients import patch_lights
    from rendspace_photo.daylight.patches import get_subdivision

    sub = get_subdivision(subdivision)
    b = sub.bounds
    E = (b[:, 3] - b[:, 2]) * (np.sin(b[:, 1]) ** 2 - np.sin(b[:, 0]) ** 2) / 2
    names, lights = patch_lights(subdivision)
    B = np.repeat(E[:, None, None, None], 3, axis=3).astype(np.float32)
    names = list(names)
    if lamp:
        B = np.concatenate([B, np.ones((1, 1, 1, 3), np.float32)])
        names.append("lamp")
        lights.append(LightInfo())
    return RenderingSpace(B, names, lights=lights), sub, E
