"""Loop data: records, readers and writers (CSV, HDF5, directory importer), cycle segmentation."""

from .record import LOAD_NAME, UNITS, LoopRecord, RecordSet

__all__ = ["LOAD_NAME", "UNITS", "LoopRecord", "RecordSet"]
