"""The MCAP flight recorder and the tools that read its files back."""

from gcs.recorder.reader import LogError, check, export_csv, inspect, iter_records, repair
from gcs.recorder.writer import Recorder, RecorderError, known_schemas, schema_text

__all__ = [
    "LogError",
    "Recorder",
    "RecorderError",
    "check",
    "export_csv",
    "inspect",
    "iter_records",
    "known_schemas",
    "repair",
    "schema_text",
]
