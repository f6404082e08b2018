"""Convert the UTFSM MR damper tests to mrid's compact HDF5 (gzip), through the importer.

Nothing here is specific to the dataset except the importer options, which are
the same as on the command line::

    mrid ceq ../shared/data/mr-damper-utfsm \\
        --pattern '(?P<amplitude>[0-9x]+)mm(?P<frequency>[0-9x]+)Hz(?P<current>[0-9x]+)A\\.txt' \\
        --decimal-mark x --columns time,displacement,velocity,force \\
        --units displacement=mm,velocity=mm/s,force=N

Usage::

    python datasets/mr_damper_utfsm/convert.py [SOURCE_DIR] [--out DIR]

SOURCE_DIR defaults to ``../shared/data/mr-damper-utfsm`` beside the repository.
Writes ``mr_damper_utfsm.h5`` and ``mr_damper_utfsm.LICENSE`` into
``src/mrid/data/`` (the package data).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np

from mrid.loops import RecordSet, read_loops, write_hdf5

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
DEFAULT_SOURCE = REPO.parent / "shared" / "data" / "mr-damper-utfsm"
DEFAULT_OUT = REPO / "src" / "mrid" / "data"

#: the importer options that describe the folder
OPTIONS = {
    "pattern": r"(?P<amplitude>[0-9x]+)mm(?P<frequency>[0-9x]+)Hz(?P<current>[0-9x]+)A\.txt",
    "decimal_mark": "x",
    "columns": "time,displacement,velocity,force",
    "units": "displacement=mm,velocity=mm/s,force=N",
}

PROVENANCE = {
    "dataset": "mr_damper_utfsm",
    "description": "Experimental force-displacement tests of a linear MR damper on an MTS "
                   "uniaxial machine (UTFSM, Chile, 2022), preprocessed by the author",
    "source_repository": "https://github.com/DanielMaurelE/vRTHS_AMBC_MRdamper",
    "source_commit": "08753ffd",
    "source_folder": "Cap7_ModeloMR/BoucWen Ajuste 2/Preprocesamiento-sinusoidales/Preprocesados/",
    "licence": "MIT, copyright (c) 2022 mequiroz (see mr_damper_utfsm.LICENSE)",
    "converter": "datasets/mr_damper_utfsm/convert.py",
    "note": "record amplitude/frequency attributes are the nominal values of the file names; each "
            "record's metadata moving_average is the author's causal moving average (a tenth of the "
            "nominal period, both channels), which mrid applies to the model's output too",
}


def author_filter_width(sample_interval: float, frequency: float) -> float:
    """The author's moving-average width [s]: ``round(1 / (10 Ts f))`` samples (sincronize.m)."""
    return round(1.0 / (10.0 * sample_interval * frequency)) * sample_interval


def declare_filter(records: RecordSet) -> RecordSet:
    """Each record with the moving average the author applied to it (``metadata["moving_average"]``),
    so a fit filters the model's output the same way (mrid.fitting.measurement_filter)."""
    out = []
    for r in records:
        ts = round(float(np.median(np.diff(r.time))), 6)
        width = author_filter_width(ts, r.frequency)
        out.append(r.with_(metadata={**r.metadata, "moving_average": f"{width:.6g}s"}))
    return RecordSet(out, metadata=records.metadata)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", nargs="?", type=Path, default=DEFAULT_SOURCE)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    records = declare_filter(read_loops(args.source, **OPTIONS))
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / "mr_damper_utfsm.h5"
    write_hdf5(records, target, compression="gzip", compression_opts=9,
               attrs={**PROVENANCE, "importer_options": repr(OPTIONS)})
    shutil.copyfile(args.source / "LICENSE", args.out / "mr_damper_utfsm.LICENSE")
    print(f"wrote {target} ({len(records)} records, {target.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
