"""Every text-file test (test_csv_io, test_lab_files) runs twice: through numpy.loadtxt (small plain files) and with
pandas forced, so the two parsers must give the same records and the same messages."""

from __future__ import annotations

import pytest

from mrid.loops import csv_io


@pytest.fixture(params=["numpy", "pandas"])
def text_parser(request, monkeypatch):
    """Used by the text-file modules (``pytestmark``)."""
    if request.param == "pandas":
        monkeypatch.setattr(csv_io, "SMALL_FILE_BYTES", -1)
    return request.param
