"""numba's cache where mrid is installed read-only (issue 12): mrid._numba_cache."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import mrid._numba_cache as nc


def test_writable_package_or_user_cache_leaves_numba_alone(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert nc.choose_cache_dir(package=tmp_path, user_cache=tmp_path / "u") is None
    ro = {str(tmp_path / "pkg")}
    monkeypatch.setattr(nc, "_writable", lambda p: not str(p).startswith(tuple(ro)))
    assert nc.choose_cache_dir(package=tmp_path / "pkg", user_cache=tmp_path / "u") is None


def test_read_only_package_and_home_fall_back_to_temp(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(nc, "_writable", lambda p: False)
    assert nc.choose_cache_dir(package=tmp_path, user_cache=tmp_path) == nc.fallback_cache_dir()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert nc.choose_cache_dir(package=tmp_path, user_cache=tmp_path) is None  # the user's wins


def test_writable_walks_up_to_an_existing_parent(tmp_path):
    assert nc._writable(tmp_path / "a" / "b")
    assert nc.numba_user_cache_dir().name in ("numba", "Cache")


def test_fallback_directory_is_used_by_numba(tmp_path):
    # a child process whose package and user caches are "read-only": the kernels it
    # compiles land in the fallback directory
    code = (
        "import mrid._numba_cache as nc, tempfile, os\n"
        f"tempfile.tempdir = {str(tmp_path)!r}\n"
        "nc._writable = lambda p: False\n"
        "nc.configure()\n"
        "import numpy as np\n"
        "from mrid.models import Dahl\n"
        "Dahl().torque(np.linspace(0, 1, 50), np.sin(np.linspace(0, 6, 50)))\n"
        "print(os.environ['NUMBA_CACHE_DIR'])\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True, timeout=300)
    cache = Path(out.stdout.strip())
    assert cache.parent == tmp_path
    assert any(cache.rglob("*dahl_z_path_into*.nbi"))
