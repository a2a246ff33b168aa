"""Layer classification by renderer naming (rendspace_photo.ingest.passes)."""
from __future__ import annotations

import pytest

from rendspace_photo.ingest.passes import classify

RGB = ("R", "G", "B")


def _c(name, bands=RGB, types=None, **kw):
    chans = tuple(f"{name}.{b}" for b in bands)
    return classify(name, 0, chans, types or ("float",) * len(chans), **kw)


@pytest.mark.parametrize("name, renderer, group", [
    ("ViewLayer.Combined_Key", "blender", "Key"),
    ("VRayLightMix_VRayLight001", "vray", "VRayLight001"),
    ("LightMix_Environment", "vray", "Environment"),
    ("RGBA_default", "arnold", "default"),
    ("C_Fill", "karma", "Fill"),
    ("beauty_rim", "renderman", "rim"),
])
def test_light_groups_by_renderer(name, renderer, group):
    ly = _c(name)
    assert (ly.kind, ly.renderer, ly.group) == ("light", renderer, group)
    assert ly.read == tuple(f"{name}.{b}" for b in RGB)


@pytest.mark.parametrize("name, bands, what", [
    ("ViewLayer.CryptoObject00", "RGBA", "Cryptomatte"),
    ("ViewLayer.Depth", "Z", "depth"), ("VRayZDepth", "Z", "depth"),
    ("ViewLayer.Normal", "XYZ", "normals"), ("N", "XYZ", "normals"),
    ("ViewLayer.Vector", "XYZW", "motion"), ("ViewLayer.Position", "XYZ", "positions"),
    ("ViewLayer.DiffCol", RGB, "albedo"), ("VRayDiffuseFilter", RGB, "albedo"),
    ("ViewLayer.Denoising Albedo", RGB, "albedo"), ("ViewLayer.IndexOB", "X", "ID"),
    ("ViewLayer.AO", RGB, "occlusion"), ("ViewLayer.Shadow Catcher", RGB, "shadow"),
    ("mystery", "UV", "neither R, G, B"),
])
def test_non_additive_passes_are_data(name, bands, what):
    ly = _c(name, tuple(bands))
    assert ly.kind == "data" and what in ly.reason, ly.reason


def test_cryptomatte_is_found_from_the_header_and_integers_are_ids():
    ly = classify("objs00", 0, ("objs00.R", "objs00.G", "objs00.B"), ("float",) * 3,
                  cryptomatte_names=("objs",))
    assert ly.kind == "data" and "Cryptomatte" in ly.reason
    assert _c("things", types=("uint",) * 3).kind == "data"


@pytest.mark.parametrize("name, kind", [
    ("ViewLayer.Combined", "beauty"), ("RGBA", "beauty"), ("beauty", "beauty"), ("C", "beauty"),
    ("ViewLayer.DiffDir", "component"), ("diffuse_direct", "component"),
    ("VRayReflection", "component"), ("directdiffuse", "component"),
    ("ViewLayer.MyShaderAOV", "component"), ("key", "plain"), ("p000", "plain"),
])
def test_beauty_components_and_plain_layers(name, kind):
    assert _c(name).kind == kind


def test_luminance_and_lowercase_bands():
    ly = _c("grey", ("Y",))
    assert ly.kind == "plain" and ly.luminance
    assert _c("key", ("red", "green", "blue")).read == ("key.red", "key.green", "key.blue")


def test_luminance_chroma_images_are_refused_as_one_layer():
    from rendspace_photo.ingest.passes import group_layers
    from rendspace_photo.io.exr_parts import ExrPart

    part = ExrPart(0, None, ("BY", "RY", "Y"), ("half",) * 3, (0, 0, 4, 4), (0, 0, 4, 4), False,
                   None)
    [(name, _, chans, types)] = group_layers([part])
    ly = classify(name, 0, chans, types)
    assert name == "beauty" and ly.kind == "data" and "luminance/chroma" in ly.reason
