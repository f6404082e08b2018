"""The bundled datasets, shipped as package data in ``mrid/data/``.

- ``seed_gearbox``: loops synthesised from Table 1 of the seed (a device with
  Table 1's parameters, 'text-order' reading), 7 currents, rotary, SI; regenerated
  bit for bit by ``datasets/seed_gearbox/make_seed_gearbox.py``.
- ``mr_damper_utfsm``: 30 real force-displacement tests of a linear MR damper
  (UTFSM 2022, MIT licence in ``mr_damper_utfsm.LICENSE``), converted by
  ``datasets/mr_damper_utfsm/convert.py``.
- ``mr_damper_utfsm_fast``: the same damper's two sine tests at 126 mm/s (5 mm @ 4 Hz,
  10 mm @ 2 Hz) at the same 5 currents, which the thesis held out of its fit; built
  from windows of the raw DAQ files by ``datasets/mr_damper_utfsm_fast/convert.py``
  (same licence).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .loops.record import RecordSet


def _data_path(name: str) -> Path:
    path = Path(str(resources.files("mrid") / "data" / name))
    if not path.is_file():
        from .exceptions import LoopFormatError

        raise LoopFormatError(f"{path}: bundled dataset missing (reinstall mrid, or regenerate "
                              "it with the script in datasets/)")
    return path


def seed_gearbox_path(fmt: str = "h5") -> Path:
    """Path of the bundled seed-gearbox loops, ``fmt`` ``"h5"`` or ``"csv"``."""
    if fmt not in ("h5", "csv"):
        raise ValueError(f"fmt must be 'h5' or 'csv', got {fmt!r}")
    return _data_path(f"seed_gearbox.{fmt}")


def utfsm_path() -> Path:
    """Path of the bundled UTFSM MR damper tests (HDF5, gzip)."""
    return _data_path("mr_damper_utfsm.h5")


def utfsm_license_path() -> Path:
    """Path of the UTFSM data's licence (MIT), which travels with the data."""
    return _data_path("mr_damper_utfsm.LICENSE")


def utfsm_fast_path() -> Path:
    """Path of the UTFSM damper's fast (126 mm/s) sine tests (HDF5, gzip)."""
    return _data_path("mr_damper_utfsm_fast.h5")


def load_seed_gearbox() -> RecordSet:
    """The seed-gearbox loops: 7 rotary records (0-1 A), rad and N*m."""
    from .loops.hdf5_io import read_hdf5

    return read_hdf5(seed_gearbox_path("h5"))


def load_utfsm() -> RecordSet:
    """The UTFSM MR damper tests: 30 linear records (5 currents x 6 conditions), m and N."""
    from .loops.hdf5_io import read_hdf5

    return read_hdf5(utfsm_path())


def load_utfsm_fast() -> RecordSet:
    """The UTFSM damper's 126 mm/s sine tests, never fitted: 10 linear records
    (5 mm @ 4 Hz and 10 mm @ 2 Hz x 5 currents), m and N."""
    from .loops.hdf5_io import read_hdf5

    return read_hdf5(utfsm_fast_path())
