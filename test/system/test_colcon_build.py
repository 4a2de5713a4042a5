"""`colcon build` of the ament_python package installs every node and the config files."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE_PARTS = ["package.xml", "setup.py", "setup.cfg", "resource", "config"]
PYTHON_PACKAGES = ["seeknet_core", "sim_bridge", "seeknet_ros"]
EXECUTABLES = [
    "seeknet",
    "seeknet_sim",
    "seeknet_segmentation",
    "seeknet_tracking",
    "seeknet_policy",
    "seeknet_record",
]


@pytest.mark.slow
def test_colcon_build_installs_nodes_and_config(tmp_path):
    colcon = Path(sys.executable).with_name("colcon")
    assert colcon.exists(), "colcon is pinned in requirements.txt; run `make test` to bootstrap"
    source = tmp_path / "src" / "seeknet"
    source.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for part in PACKAGE_PARTS + PYTHON_PACKAGES:
        src = REPO / part
        if src.is_dir():
            shutil.copytree(src, source / part, ignore=ignore)
        else:
            shutil.copy2(src, source / part)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    result = subprocess.run(
        [str(colcon), "build", "--base-paths", "src"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    install = tmp_path / "install" / "seeknet"
    for exe in EXECUTABLES:
        assert (install / "lib" / "seeknet" / exe).is_file(), exe
    assert (install / "share" / "seeknet" / "package.xml").is_file()
    assert (
        install / "share" / "ament_index" / "resource_index" / "packages" / "seeknet"
    ).is_file()
    assert list((install / "share" / "seeknet" / "config").glob("*.yaml")), "config not installed"
