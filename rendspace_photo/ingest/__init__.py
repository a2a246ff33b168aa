"""Ingest: captures (RAW, EXR, TIFF, PNG, JPEG) → a linear, exposure-normalised, aligned space."""
from .manifest import IngestPlan, LightPlan, load_manifest
from .pipeline import STAGES, ingest, ingest_files, parse_light_args, plan_from_args

__all__ = ["IngestPlan", "LightPlan", "STAGES", "ingest", "ingest_files", "load_manifest",
           "parse_light_args", "plan_from_args"]
