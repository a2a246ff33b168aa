"""io.video.write_video: H.264 (libx264, yuv420p, BT.709 tags, +faststart) through FFmpeg."""
import struct
import warnings

import numpy as np
import pytest

from rendspace_photo.errors import InputError, RendspaceWarning
from rendspace_photo.io.video import write_video
from tests.helpers import failing_ffmpeg

# PSNR of the decoded frames against the written codes. Measured (CRF 18, veryfast) on these
# smooth, 10 %-noisy frames (the bench's kind of render), 6 frames at each of 63×95, 64×95,
# 63×96, 96×128 and 240×320: 39.3–41.4 dB through OpenCV's decoder (which reads 4:2:0 back about
# one code darker on average). Frames of ~20 px fall to 35 dB (few blocks), so the tests use
# ≥ 63 px. A bound 2.3 dB below the lowest leaves room for another x264 build; the neighbouring
# frame (one lost or out of order) scores 12–17 dB.
PSNR_DB = 37.0
# A flat colour survives 4:2:0 untouched; the limited-range Y'CbCr codes (219 and 224 levels for
# 256) round by up to ~1 code per channel and OpenCV's decoder adds ~1: measured ≤ 2 codes.
FLAT_CODES = 3


def _frames(n, H, W, seed=3):
    """``n`` smooth RGB code frames: a soft blob of light with 10 % multiplicative noise."""
    rng = np.random.default_rng(seed)
    y = np.linspace(-1, 1, H)[:, None]
    x = np.linspace(-1, 1, W)[None, :]
    out = []
    for _ in range(n):
        cx, cy = rng.uniform(-0.6, 0.6, 2)
        base = 1.0 / (1 + 4 * ((x - cx) ** 2 + (y - cy) ** 2))
        img = (base[:, :, None] * (0.9 + 0.1 * rng.random((H, W, 3)))
               * rng.uniform(0.5, 1.0, 3))
        out.append(np.round(255 * img ** (1 / 2.2)).astype(np.uint8))
    return out


def _decode(path):
    """Every frame, RGB, as OpenCV reads it back."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(np.ascontiguousarray(f[:, :, ::-1]))
    cap.release()
    return frames


def _psnr(a, b) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0 ** 2 / mse)) if mse else np.inf


def _stream(path):
    """FFmpeg's account of the file (``ffmpeg -i``): codec, pixel format with its colour tags
    (range, matrix/primaries/transfer), size, fps, and the frames it decodes."""
    import re
    import subprocess

    import imageio_ffmpeg

    info = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                          capture_output=True, text=True).stderr
    m = re.search(r"Video: (\w+) .*?, (yuv\w+\([^)]*\)), (\d+)x(\d+).*?, ([\d.]+) fps", info)
    assert m, info
    return {"codec": m[1], "pix_fmt": m[2], "size": (int(m[3]), int(m[4])), "fps": float(m[5]),
            "frames": imageio_ffmpeg.count_frames_and_secs(str(path))[0]}


def _top_boxes(path):
    """The MP4's top-level box types, in file order."""
    data = path.read_bytes()
    kinds, i = [], 0
    while i + 8 <= len(data):
        size, kind = struct.unpack(">I4s", data[i:i + 8])
        if size == 1:
            size = struct.unpack(">Q", data[i + 8:i + 16])[0]
        kinds.append(kind.decode("latin-1"))
        if size < 8:
            break
        i += size
    return kinds


def test_h264_decodes_with_its_frames_and_tags(tmp_path):
    frames = _frames(7, 96, 128)
    path = tmp_path / "v.mp4"
    assert write_video(path, iter(frames), fps=12.0) == 7
    meta = _stream(path)
    assert meta["codec"] == "h264" and meta["size"] == (128, 96) and meta["fps"] == 12.0
    assert meta["frames"] == 7
    # yuv420p, limited range, BT.709 matrix / BT.709 primaries / the sRGB curve the codes carry
    assert meta["pix_fmt"].startswith("yuv420p(tv, bt709/bt709/iec61966-2-1"), meta["pix_fmt"]
    boxes = _top_boxes(path)
    assert boxes.index("moov") < boxes.index("mdat"), boxes      # +faststart
    back = _decode(path)
    assert len(back) == 7
    for a, b in zip(frames, back):
        assert b.shape == a.shape
        assert _psnr(a, b) >= PSNR_DB


def test_flat_colours_keep_their_codes(tmp_path):
    """The RGB → Y'CbCr matrix is the tagged BT.709 one (BT.601 would move green by ~20)."""
    colours = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (200, 50, 30), (30, 160, 220),
               (128, 128, 128), (250, 250, 250), (5, 5, 5)]
    frames = [np.full((32, 48, 3), c, np.uint8) for c in colours]
    write_video(tmp_path / "c.mp4", frames, fps=10.0)
    back = _decode(tmp_path / "c.mp4")
    assert len(back) == len(colours)
    for c, b in zip(colours, back):
        err = np.abs(b[8:-8, 8:-8].astype(int) - np.array(c)).max()
        assert err <= FLAT_CODES, (c, b[16, 24])


@pytest.mark.parametrize("H,W", [(63, 95), (64, 95), (63, 96)])
def test_odd_sides_are_padded_by_repeating_the_edge(tmp_path, H, W):
    frames = _frames(3, H, W, seed=5)
    path = tmp_path / "odd.mp4"
    with pytest.warns(RendspaceWarning, match=f"{W}×{H} frames are written as "
                                              f"{W + W % 2}×{H + H % 2}"):
        assert write_video(path, frames, fps=10.0) == 3
    assert _stream(path)["size"] == (W + W % 2, H + H % 2)
    back = _decode(path)
    assert len(back) == 3
    for a, b in zip(frames, back):
        assert b.shape == (H + H % 2, W + W % 2, 3)
        assert _psnr(a, b[:H, :W]) >= PSNR_DB
        padded = np.pad(a, ((0, H % 2), (0, W % 2), (0, 0)), mode="edge")
        assert _psnr(padded, b) >= PSNR_DB       # the added row/column repeats the edge


def test_even_sides_do_not_warn(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        write_video(tmp_path / "e.mp4", _frames(1, 16, 24), fps=10.0)


def test_display_p3_is_tagged_with_its_primaries(tmp_path):
    write_video(tmp_path / "p3.mp4", _frames(2, 16, 16), fps=24000 / 1001, display="display-p3")
    meta = _stream(tmp_path / "p3.mp4")
    assert meta["pix_fmt"].startswith("yuv420p(tv, bt709/smpte432/iec61966-2-1"), meta["pix_fmt"]
    assert meta["fps"] == pytest.approx(24000 / 1001, abs=0.005)   # passed as 24000/1001


def test_write_video_checks_its_input(tmp_path):
    frames = [np.full((16, 24, 3), 40 * i, np.uint8) for i in range(3)]
    assert write_video(tmp_path / "v.mp4", iter(frames), fps=10.0) == 3
    assert len(_decode(tmp_path / "v.mp4")) == 3
    before = (tmp_path / "v.mp4").read_bytes()
    with pytest.raises(InputError, match="exists"):
        write_video(tmp_path / "v.mp4", frames, fps=10.0)
    assert (tmp_path / "v.mp4").read_bytes() == before
    bad = frames[:1] + [np.zeros((16, 20, 3), np.uint8)]
    with pytest.raises(InputError, match="frame 1"):
        write_video(tmp_path / "w.mp4", bad, fps=10.0)
    with pytest.raises(InputError, match="frame 0 is float32"):
        write_video(tmp_path / "w.mp4", [frames[0].astype(np.float32)], fps=10.0)
    with pytest.raises(InputError, match="at least one"):
        write_video(tmp_path / "w.mp4", [], fps=10.0)
    with pytest.raises(InputError, match="at least one"):
        write_video(tmp_path / "w.mp4", [], fps=10.0, size=(24, 16))
    for fps in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InputError, match="frame rate"):
            write_video(tmp_path / "w.mp4", frames, fps=fps)
    with pytest.raises(InputError, match=r"\.mp4/\.m4v/\.mov"):
        write_video(tmp_path / "w.avi", frames, fps=10.0)
    with pytest.raises(InputError, match="unknown display"):
        write_video(tmp_path / "w.mp4", frames, fps=10.0, display="rec2020")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]   # no partial file


def test_ffmpeg_failure_is_an_oserror_and_leaves_no_file(tmp_path, monkeypatch):
    failing_ffmpeg(monkeypatch)
    with pytest.raises(OSError, match="FFmpeg .*no-such-option") as exc:
        write_video(tmp_path / "v.mp4", _frames(40, 64, 64), fps=10.0)
    assert not isinstance(exc.value, BrokenPipeError)   # the CLI reads that as "reader left"
    assert list(tmp_path.iterdir()) == []


def test_no_ffmpeg_binary_is_an_oserror_before_any_file(tmp_path, monkeypatch):
    import imageio_ffmpeg

    def missing():
        raise RuntimeError("No ffmpeg exe could be found.")
    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", missing)
    with pytest.raises(OSError, match="no FFmpeg binary"):
        write_video(tmp_path / "v.mp4", _frames(2, 16, 16), fps=10.0)
    assert list(tmp_path.iterdir()) == []
