"""Layering rules from ARCHITECTURE.md, checked on the real packages."""

import subprocess
import sys

from ratslam.errors import RatsimError


def test_ratslam_imports_no_simulator_or_framework():
    code = (
        "import sys, pkgutil, importlib, ratslam\n"
        "for m in pkgutil.walk_packages(ratslam.__path__, 'ratslam.'):\n"
        "    importlib.import_module(m.name)\n"
        "bad = sorted(n for n in sys.modules if n.split('.')[0] in "
        "{'mujoco', 'gymnasium', 'sim', 'tasks', 'benchmarks'})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_error_message_names_file_field_and_value():
    err = RatsimError("must be positive", file="floor.json", field="walls[3].thickness", value=-0.1)
    assert str(err) == "floor.json: walls[3].thickness=-0.1: must be positive"
    assert err.file == "floor.json" and err.field == "walls[3].thickness" and err.value == -0.1
