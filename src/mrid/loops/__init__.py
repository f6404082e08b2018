"""Loop data: records, readers and writers (CSV, HDF5, directory importer), cycle segmentation."""

from .csv_io import read_csv, write_csv
from .cycles import Cycle, Segmentation, estimate_frequency, segment_cycles
from .directory import read_directory
from .hdf5_io import read_hdf5, write_hdf5
from .io import loop_format, read_loops, write_loops
from .record import LOAD_NAME, UNITS, LoopRecord, RecordSet

__all__ = [
    "LOAD_NAME", "UNITS", "Cycle", "LoopRecord", "RecordSet", "Segmentation",
    "estimate_frequency", "loop_format", "read_csv", "read_directory", "read_hdf5",
    "read_loops", "segment_cycles", "write_csv", "write_hdf5", "write_loops",
]
