"""Small EXRs laid out as renderers write them, with the light groups they hold (ground truth).

Each writer puts known light-group images beside the passes a real render carries — the beauty
(their sum), shading components, Cryptomatte IDs (values up to 2e18), depth, normals, motion
vectors, positions, albedo — in the naming of one renderer (docs/renderers.md), single-part or
one part per pass. :func:`write_renderer_exr` returns the light images an ingest must find.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Part", "write_parts", "write_renderer_exr", "RENDERERS"]


@dataclass
class Part:
    """One part: channel names, (h, w, c) pixels, pixel type, data-window origin, display size."""

    channels: list[str]
    data: np.ndarray
    name: str | None = None
    pixel: str = "float"
    origin: tuple[int, int] = (0, 0)
    display: tuple[int, int] | None = None     # (width, height), default the data size
    attributes: dict = field(default_factory=dict)


def write_parts(path, parts: list[Part], *, attributes=None, deep: bool = False) -> Path:
    """Write ``parts`` as one OpenEXR file (multi-part when there are several)."""
    import OpenImageIO as oiio

    specs = []
    for p in parts:
        h, w, c = p.data.shape
        assert c == len(p.channels), (c, p.channels)
        spec = oiio.ImageSpec(w, h, c, oiio.TypeDesc(p.pixel))
        spec.channelnames = tuple(p.channels)
        spec.x, spec.y = p.origin
        dw, dh = p.display or (w, h)
        spec.full_x, spec.full_y, spec.full_width, spec.full_height = 0, 0, dw, dh
        if p.name:
            spec.attribute("oiio:subimagename", p.name)
        spec.deep = deep
        for k, v in {**(attributes or {}), **p.attributes}.items():
            if isinstance(v, tuple):
                spec.attribute(k, f"float[{len(v)}]", v)
            else:
                spec.attribute(k, str(v))
        specs.append(spec)
    if deep:
        buf = oiio.ImageBuf(specs[0])
        assert buf.write(str(path)), buf.geterror()
        return Path(path)
    out = oiio.ImageOutput.create(str(path))
    if out is None:                             # no writer for the extension
        raise OSError(f"cannot write {str(path)!r}: {oiio.geterror()}")
    assert out.open(str(path), tuple(specs)), out.geterror()
    for i, (spec, p) in enumerate(zip(specs, parts)):
        if i:
            assert out.open(str(path), spec, "AppendSubimage"), out.geterror()
        assert out.write_image(np.ascontiguousarray(p.data, np.float32)), out.geterror()
    out.close()
    return Path(path)


def _crypto(rng, h, w, k=4) -> np.ndarray:
    """Cryptomatte-like ID/coverage pairs: float32 hashes up to 2e18 and coverages."""
    ids = rng.choice(np.array([2e18, -3.1e17, 7.5e12, 1.2e-30], np.float32), (h, w, k // 2))
    cov = rng.uniform(0, 1, (h, w, k // 2)).astype(np.float32)
    return np.stack([ids, cov], axis=3).reshape(h, w, k)


def _data(rng, h, w, c, scale=1.0) -> np.ndarray:
    return (rng.uniform(-1, 1, (h, w, c)) * scale).astype(np.float32)


RENDERERS = ("blender", "blender-multipart", "vray", "arnold", "karma", "renderman")


def write_renderer_exr(renderer: str, path, *, rng, height: int = 12, width: int = 16,
                       groups=("Key", "Fill", "Rim")) -> dict[str, np.ndarray]:
    """Write an EXR in ``renderer``'s naming; returns ``{light name: (H, W, 3) image}``.

    The light images are float32 and stored as float, so an ingest must return them exactly.
    """
    H, W = height, width
    lights = {g: rng.uniform(0.0, 4.0, (H, W, 3)).astype(np.float32) for g in groups}
    beauty = np.sum(list(lights.values()), axis=0).astype(np.float32)
    alpha = np.ones((H, W, 1), np.float32)
    comp = (0.5 * beauty).astype(np.float32)
    crypto = _crypto(rng, H, W)
    rgb, rgba, xyz = list("RGB"), list("RGBA"), list("XYZ")

    def ch(prefix, bands):
        return [f"{prefix}.{b}" for b in bands]

    if renderer in ("blender", "blender-multipart"):
        vl = "ViewLayer"
        passes = [(ch(f"{vl}.Combined", rgba), np.concatenate([beauty, alpha], 2))]
        passes += [(ch(f"{vl}.Combined_{g}", rgb), im) for g, im in lights.items()]
        passes += [(ch(f"{vl}.Depth", "Z"), _data(rng, H, W, 1, 100)),
                   (ch(f"{vl}.Normal", xyz), _data(rng, H, W, 3)),
                   (ch(f"{vl}.Vector", "XYZW"), _data(rng, H, W, 4, 5)),
                   (ch(f"{vl}.Position", xyz), _data(rng, H, W, 3, 10)),
                   (ch(f"{vl}.DiffCol", rgb), _data(rng, H, W, 3)),
                   (ch(f"{vl}.DiffDir", rgb), comp),
                   (ch(f"{vl}.Denoising Albedo", rgb), _data(rng, H, W, 3)),
                   (ch(f"{vl}.Denoising Normal", xyz), _data(rng, H, W, 3)),
                   (ch(f"{vl}.IndexOB", "X"), _data(rng, H, W, 1, 9)),
                   (ch(f"{vl}.CryptoObject00", rgba), crypto),
                   (ch(f"{vl}.Shadow Catcher", rgb), _data(rng, H, W, 3))]
        attrs = {"cryptomatte/a1b2c3d/name": f"{vl}.CryptoObject",
                 "cryptomatte/a1b2c3d/hash": "MurmurHash3_32"}
        if renderer == "blender":
            chans = [c for cs, _ in passes for c in cs]
            write_parts(path, [Part(chans, np.concatenate([d for _, d in passes], 2))],
                        attributes=attrs)
        else:
            write_parts(path, [Part(cs, d, name=cs[0].rpartition(".")[0]) for cs, d in passes],
                        attributes=attrs)
    elif renderer == "vray":                 # single part; LightMix per light; V-Ray elements
        passes = [(rgba, np.concatenate([beauty, alpha], 2))]
        passes += [(ch(f"VRayLightMix_{g}", rgb), im) for g, im in lights.items()]
        passes += [(ch("CryptoObject00", rgba), crypto), (ch("CryptoObject01", rgba), crypto),
                   (ch("CryptoMaterial00", rgba), crypto), (ch("CryptoMaterial01", rgba), crypto),
                   (ch("VRayDiffuseFilter", rgb), _data(rng, H, W, 3)),
                   (ch("VRayReflection", rgb), comp), (ch("VRayLighting", rgb), comp),
                   (ch("VRayZDepth", "Z"), _data(rng, H, W, 1, 50)),
                   (ch("VRayVelocity", xyz), _data(rng, H, W, 3)),
                   (ch("VRayNormals", xyz), _data(rng, H, W, 3))]
        chans = [c for cs, _ in passes for c in cs]
        write_parts(path, [Part(chans, np.concatenate([d for _, d in passes], 2))],
                    attributes={"cryptomatte/0f1e2d3/name": "CryptoObject",
                                "cryptomatte/9a8b7c6/name": "CryptoMaterial"})
    elif renderer == "arnold":               # one part per AOV (driver_exr multipart)
        parts = [Part(rgba + ["Z"], np.concatenate([beauty, alpha, _data(rng, H, W, 1, 9)], 2),
                      name="rgba")]
        parts += [Part(ch(f"RGBA_{g}", rgba), np.concatenate([im, alpha], 2), name=f"RGBA_{g}")
                  for g, im in lights.items()]
        parts += [Part(ch("N", xyz), _data(rng, H, W, 3), name="N"),
                  Part(ch("P", xyz), _data(rng, H, W, 3), name="P"),
                  Part(ch("diffuse_direct", rgb), comp, name="diffuse_direct"),
                  Part(ch("albedo", rgb), _data(rng, H, W, 3), name="albedo"),
                  Part(["ID"], np.zeros((H, W, 1), np.float32), name="ID", pixel="uint"),
                  Part(ch("crypto_object00", rgba), crypto, name="crypto_object00")]
        write_parts(path, parts)
    elif renderer == "karma":                # one part per render var, unprefixed channels
        parts = [Part(rgba, np.concatenate([beauty, alpha], 2), name="C")]
        parts += [Part(rgb, im, name=f"C_{g}") for g, im in lights.items()]
        parts += [Part(rgb, comp, name="directdiffuse"), Part(xyz, _data(rng, H, W, 3), name="N"),
                  Part(["Z"], _data(rng, H, W, 1, 9), name="depth"),
                  Part(rgb, _data(rng, H, W, 3), name="albedo")]
        write_parts(path, parts)
    elif renderer == "renderman":            # single part, display channels per light group
        passes = [(rgba, np.concatenate([beauty, alpha], 2))]
        passes += [(ch(f"beauty_{g}", rgb), im) for g, im in lights.items()]
        passes += [(ch("directDiffuse", rgb), comp), (ch("z", "Z"), _data(rng, H, W, 1, 9)),
                   (ch("Nn", xyz), _data(rng, H, W, 3)),
                   (ch("albedo", rgb), _data(rng, H, W, 3))]
        chans = [c for cs, _ in passes for c in cs]
        write_parts(path, [Part(chans, np.concatenate([d for _, d in passes], 2))])
    else:
        raise ValueError(f"unknown renderer {renderer!r}; valid: {', '.join(RENDERERS)}")
    return lights
