"""The machine check (python3 -m gdpnet check) and the CPU test made before the native
module is loaded (gdpnet/_cpu.py)."""
import json
import os
import subprocess
import sys

import pytest

import gdpnet
from gdpnet import _cpu

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_check_runs_the_core_and_reports_the_build():
    r = subprocess.run([sys.executable, "-m", "gdpnet", "check", "--json"], capture_output=True,
                       text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["ok"] is True
    assert set(info["checks"]) == {"audio", "predict", "mesh"}
    assert all(c["ok"] for c in info["checks"].values())
    assert info["build"]["isa"].startswith("x86-64")
    assert info["module"] == gdpnet._native.__file__


def test_build_info_matches_the_cpu_it_runs_on():
    info = gdpnet._native.build_info
    flags = _cpu.cpu_flags()
    if info["isa"] == "x86-64-v4":
        assert "avx512f" in flags
    if info["isa"] in ("x86-64-v3", "x86-64-v4"):
        assert {"avx2", "fma"} <= flags


def test_missing_flags_are_named(tmp_path):
    req = tmp_path / "_native.requires"
    req.write_text("x86-64-v3 avx2 fma gdpnet_no_such_flag\n")
    level, missing = _cpu.missing_flags(str(req))
    assert level == "x86-64-v3"
    assert missing == ["gdpnet_no_such_flag"]
    req.write_text("x86-64-v3 " + " ".join(sorted(_cpu.cpu_flags())[:5]) + "\n")
    assert _cpu.missing_flags(str(req))[1] == []
    assert _cpu.missing_flags(str(tmp_path / "absent"))[1] == []  # a developer build


def test_import_refuses_a_module_this_cpu_cannot_run(tmp_path):
    """A package whose module needs a flag this CPU lacks fails to import with a message,
    before the module is loaded (no SIGILL)."""
    pkg = tmp_path / "gdpnet"
    pkg.mkdir()
    src = os.path.dirname(gdpnet.__file__)
    for name in os.listdir(src):
        if name.endswith(".py") or name.endswith(".so"):
            os.symlink(os.path.join(src, name), pkg / name)
    (pkg / "_native.requires").write_text("x86-64-v9 avx2 gdpnet_no_such_flag\n")
    r = subprocess.run([sys.executable, "-c", "import gdpnet"], capture_output=True, text=True,
                       cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(tmp_path)}, timeout=60)
    assert r.returncode == 1
    assert "ImportError" in r.stderr
    assert "x86-64-v9" in r.stderr and "gdpnet_no_such_flag" in r.stderr
    assert "avx2" not in r.stderr.split("lacks", 1)[1].split(".")[0]


@pytest.mark.parametrize("argv", [["--json"], []])
def test_check_main_in_process(argv, capsys):
    from gdpnet import check

    assert check.main(argv) == 0
    out = capsys.readouterr().out
    assert ("this machine runs GDPnet" in out) or json.loads(out)["ok"]
