"""Ingest: captures (RAW, EXR, TIFF, PNG, JPEG) → a linear, exposure-normalised, aligned space.

The names below are imported on first use (PEP 562), so that reading a manifest's constants
(``rendspace --help`` lists ``ALIGN_MODES``) does not import the decoders (numba, rawpy).
"""
from .._lazy import lazy_exports

__all__ = ["IngestPlan", "LightPlan", "STAGES", "ingest", "ingest_to_file", "ingest_files",
           "load_manifest", "parse_light_args", "plan_from_args"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "IngestPlan": ".manifest", "LightPlan": ".manifest", "load_manifest": ".manifest",
    "STAGES": ".pipeline", "ingest": ".pipeline", "ingest_to_file": ".pipeline",
    "ingest_files": ".pipeline", "parse_light_args": ".args", "plan_from_args": ".args"})
