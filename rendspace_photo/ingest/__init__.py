"""Ingest: captures (RAW, EXR, TIFF, PNG, JPEG) → a linear, exposure-normalised, aligned space.

The names below are imported on first use (PEP 562), so that reading a manifest's constants
(``rendspace --help`` lists ``ALIGN_MODES``) does not import the decoders (numba, rawpy).
"""
__all__ = ["IngestPlan", "LightPlan", "STAGES", "ingest", "ingest_files", "load_manifest",
           "parse_light_args", "plan_from_args"]

_LAZY = {"IngestPlan": ".manifest", "LightPlan": ".manifest", "load_manifest": ".manifest",
         "STAGES": ".pipeline", "ingest": ".pipeline", "ingest_files": ".pipeline",
         "parse_light_args": ".pipeline", "plan_from_args": ".pipeline"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
