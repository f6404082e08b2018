"""Loop data: records, readers and writers (CSV, HDF5, folders), setpoint grouping, cycle segmentation."""

from .csv_io import read_csv, write_csv
from .cycles import Cycle, Segmentation, estimate_frequency, segment_cycles
from .directory import read_directory
from .hdf5_io import read_hdf5, write_hdf5
from .io import loop_format, read_loops, write_loops
from .mat_io import read_mat
from .record import LOAD_NAME, UNITS, LoopRecord, RecordSet
from .setpoints import Setpoint, default_tolerance, group_setpoints

__all__ = [
    "LOAD_NAME", "UNITS", "Cycle", "LoopRecord", "RecordSet", "Segmentation", "Setpoint",
    "default_tolerance", "estimate_frequency", "group_setpoints", "loop_format", "read_csv",
    "read_directory", "read_hdf5", "read_loops", "read_mat", "segment_cycles", "write_csv", "write_hdf5",
    "write_loops",
]
