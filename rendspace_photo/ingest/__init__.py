"""Ingest: files → a RenderingSpace (linear float inputs at this stage)."""
from .pipeline import ingest_files, parse_light_args

__all__ = ["ingest_files", "parse_light_args"]
