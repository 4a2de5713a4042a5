"""The launcher with small test nodes as real processes over DDS on loopback.

Covers validation messages, the ``--ros-args`` translation, interleaved prefixed logs, respawn,
stop escalation (SIGINT -> SIGTERM -> SIGKILL), Fast DDS shared-memory clean-up after a SIGKILL,
the ``seeknet launch`` command under SIGTERM, and a recorder entry whose bag holds every frame
from its first to its last, also after a SIGKILL and ``seeknet bag repair``.
"""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from seeknet_ros import bag as bagmod
from seeknet_ros.launch import (
    SHM_DIR,
    LaunchDescription,
    Launcher,
    NodeEntry,
    load_launch_file,
    node_command,
)

NODES = Path(__file__).resolve().parent / "nodes"
TALKER = str(NODES / "image_talker.py")
STUBBORN = str(NODES / "stubborn.py")


def _write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "launch.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); it has exited all the same.
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"nodes": [{"executable": "python", "bogus": 1}]}, r"nodes\[0\]\.bogus: unknown field"),
        ({"nodes": [{"name": "a"}]}, r"nodes\[0\]\.executable: required"),
        (
            {"nodes": [{"executable": "no_such_program_xyz"}]},
            r"nodes\[0\]\.executable: .*not found",
        ),
        (
            {"nodes": [{"executable": "python"}, {"executable": "python"}]},
            r"nodes\[1\]\.name: duplicate name 'python'",
        ),
        (
            {"nodes": [{"executable": "python", "namespace": "robot-0"}]},
            r"nodes\[0\]\.namespace: 'robot-0' is not a valid ROS namespace",
        ),
        (
            {"nodes": [{"executable": "python", "parameters": ["missing.yaml"]}]},
            r"nodes\[0\]\.parameters\[0\]: no such file 'missing.yaml'",
        ),
        (
            {"nodes": [{"executable": "python", "respawn": "yes"}]},
            r"nodes\[0\]\.respawn: expected true or false",
        ),
        (
            {"nodes": [{"executable": "python", "log_level": "loud"}]},
            r"nodes\[0\]\.log_level: expected one of",
        ),
        ({"nodes": []}, r"nodes: the launch description starts no process"),
        (
            {"sigint_timeout": 0, "nodes": [{"executable": "python"}]},
            r"sigint_timeout: must be > 0",
        ),
    ],
)
def test_launch_file_errors_name_the_field(tmp_path, data, message):
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError, match=str(path).replace(".", r"\.") + ": " + message):
        load_launch_file(path)


def test_ros_args_translation(tmp_path):
    (tmp_path / "params.yaml").write_text("/**:\n  ros__parameters: {}\n")
    entry = NodeEntry(
        name="seg",
        executable="python",
        arguments=("node.py", "--flag"),
        parameters=("params.yaml",),
        params={"threads": 2, "name": "1", "flags": [1, 2], "ok": True},
        namespace="robot_0",
        remappings={"camera/image_raw": "/cam"},
        use_sim_time=True,
        log_level="warn",
    )
    command = node_command(entry, tmp_path)
    assert command[0] == str(Path(sys.executable).parent / "python") or command[0].endswith(
        "python"
    )
    assert command[1:] == [
        "node.py",
        "--flag",
        "--ros-args",
        "-r",
        "__ns:=/robot_0",
        "-r",
        "camera/image_raw:=/cam",
        "--params-file",
        str((tmp_path / "params.yaml").resolve()),
        "-p",
        "use_sim_time:=true",
        "-p",
        "threads:=2",
        "-p",
        'name:="1"',
        "-p",
        "flags:=[1, 2]",
        "-p",
        "ok:=true",
        "--log-level",
        "warn",
    ]


@pytest.fixture(autouse=True)
def _children_on_their_own_domain(monkeypatch):
    """The launched children get a ROS domain no participant of this test process is on.

    Fast DDS peers map each other's shared-memory segments; a participant of this process
    (e.g. the session's in-process ROS context) that discovered a child would keep the
    child's segment legitimately in use, and the launcher rightly would not delete it.
    """
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain % 100 + 1))


def _launcher(nodes, stream, **kwargs) -> Launcher:
    description = LaunchDescription(nodes=tuple(nodes), **kwargs)
    return Launcher(description, NODES, stream=stream)


@pytest.mark.timeout(60)
def test_recorder_entry_keeps_every_frame_and_stop_leaves_nothing(tmp_path):
    stream = io.StringIO()
    out = tmp_path / "bag"
    launcher = _launcher(
        [
            NodeEntry(
                name="talker", executable="python", arguments=(TALKER,), namespace="robot_0"
            ),
            NodeEntry(
                name="record",
                executable="seeknet_record",
                arguments=("-o", str(out), "camera/image_raw", "--discovery-period", "0.2"),
                namespace="robot_0",
            ),
        ],
        stream,
    )
    with launcher:
        assert launcher.wait_until(
            lambda: "recording /robot_0/camera/image_raw" in stream.getvalue(), 30
        )
        time.sleep(1.5)  # about 30 frames
        pids = [p.pid for p in launcher.processes]
        shm = set().union(*(p.shm_names for p in launcher.processes))
    assert shm, "Fast DDS shared memory of the children was never seen"
    assert all(not _pid_alive(pid) for pid in pids)
    assert [p.returncode for p in launcher.processes] == [0, 0]
    assert not [name for name in shm if (SHM_DIR / name).exists() and "port" not in name]
    log = stream.getvalue()
    assert re.search(r"^\[record\] .*wrote \d+ messages on 1 topics", log, re.M)
    with bagmod.Bag(out) as bag:
        frames = [int(bag.deserialize(m).header.frame_id) for m in bag.messages()]
    assert len(frames) >= 10
    assert frames == list(range(frames[0], frames[0] + len(frames)))  # no frame lost


@pytest.mark.timeout(60)
def test_respawn_restarts_a_crashed_node(tmp_path):
    stream = io.StringIO()
    launcher = _launcher(
        [
            NodeEntry(
                name="crasher",
                executable="python",
                arguments=(TALKER,),
                params={"crash_after": 0.5},
                respawn=True,
                respawn_delay=0.2,
            )
        ],
        stream,
    )
    with launcher:
        proc = launcher.process("crasher")
        assert launcher.wait_until(lambda: proc.starts >= 2, 40)
    log = stream.getvalue()
    assert "[launch] crasher exited with code 3" in log and "[launch] respawning crasher" in log


@pytest.mark.timeout(60)
def test_required_node_exit_ends_the_launch(tmp_path):
    stream = io.StringIO()
    launcher = _launcher(
        [
            NodeEntry(
                name="crasher",
                executable="python",
                arguments=(TALKER,),
                params={"crash_after": 0.3},
                required=True,
            ),
            NodeEntry(name="other", executable="python", arguments=(STUBBORN,)),
        ],
        stream,
        sigint_timeout=0.5,
    )
    assert launcher.run() == 1
    assert not launcher.process("other").alive()
    assert "required process crasher exited" in stream.getvalue()


@pytest.mark.timeout(60)
def test_stop_escalates_sigint_sigterm_sigkill(tmp_path):
    stream = io.StringIO()
    launcher = _launcher(
        [
            NodeEntry(name="deaf_to_int", executable="python", arguments=(STUBBORN,)),
            NodeEntry(
                name="deaf_to_both",
                executable="python",
                arguments=(STUBBORN, "--ignore-term"),
            ),
        ],
        stream,
        sigint_timeout=0.5,
        sigterm_timeout=0.5,
    )
    with launcher:
        assert launcher.wait_until(lambda: stream.getvalue().count("stubborn ready") == 2, 30)
    assert launcher.process("deaf_to_int").returncode == -signal.SIGTERM
    assert launcher.process("deaf_to_both").returncode == -signal.SIGKILL
    log = stream.getvalue()
    # Reverse order: the last entry is stopped first, and its exit is reported before the
    # next one is signalled.
    assert log.index("deaf_to_both still running") < log.index("deaf_to_both killed by SIGKILL")
    assert log.index("deaf_to_both killed by SIGKILL") < log.index("deaf_to_int still running")
    assert log.index("deaf_to_int still running") < log.index("deaf_to_int killed by SIGTERM")


@pytest.mark.timeout(60)
def test_sigkilled_child_leaves_no_shared_memory(tmp_path):
    stream = io.StringIO()
    launcher = _launcher(
        [NodeEntry(name="talker", executable="python", arguments=(TALKER,))], stream
    )
    with launcher:
        proc = launcher.process("talker")
        assert launcher.wait_until(lambda: any("port" not in n for n in proc.shm_names), 30)
        segments = {n for n in proc.shm_names if "port" not in n}
        assert all((SHM_DIR / n).exists() for n in segments)
        os.kill(proc.pid, signal.SIGKILL)
        assert launcher.wait_until(lambda: proc.returncode is not None, 10)
        assert not [n for n in segments if (SHM_DIR / n).exists()]
    assert "talker killed by SIGKILL" in stream.getvalue()


@pytest.mark.timeout(90)
def test_seeknet_launch_command_sigterm_and_recorder_sigkill_repair(tmp_path):
    out = tmp_path / "bag"
    path = _write(
        tmp_path,
        {
            "sigint_timeout": 3.0,
            "nodes": [
                {"name": "talker", "executable": "python", "arguments": [TALKER]},
                {
                    "name": "record",
                    "executable": "seeknet_record",
                    "arguments": ["-o", str(out), "camera/image_raw", "--flush-period", "0.2"],
                },
            ],
        },
    )
    seeknet = str(Path(sys.executable).parent / "seeknet")
    launch = subprocess.Popen(
        [seeknet, "launch", str(path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    lines: list[str] = []
    assert launch.stdout is not None
    deadline = time.monotonic() + 40
    while time.monotonic() < deadline:
        line = launch.stdout.readline()
        lines.append(line)
        if "recording /camera/image_raw" in line:
            break
    pids = {
        m.group(1): int(m.group(2))
        for m in re.finditer(r"started (\w+) \(pid (\d+)\)", "".join(lines))
    }
    assert set(pids) == {"talker", "record"}
    time.sleep(1.5)
    os.kill(pids["record"], signal.SIGKILL)  # the recorder dies without closing its bag
    time.sleep(0.5)
    launch.send_signal(signal.SIGTERM)
    rest, _ = launch.communicate(timeout=30)
    assert launch.returncode == 0, rest
    assert "SIGTERM: stopping all processes" in rest and "record killed by SIGKILL" in rest
    assert not any(_pid_alive(pid) for pid in pids.values())
    with pytest.raises(UserError, match=r"unfinished recording.*seeknet bag repair"):
        bagmod.Bag(out)
    report = bagmod.repair(out, tmp_path / "fixed")
    assert report.messages >= 10  # 1.5 s at 20 Hz, flushed every 0.2 s
    with bagmod.Bag(tmp_path / "fixed") as bag:
        frames = [int(bag.deserialize(m).header.frame_id) for m in bag.messages()]
    assert frames == list(range(frames[0], frames[0] + len(frames)))


@pytest.mark.timeout(60)
def test_recorder_closes_a_valid_bag_on_sigterm(tmp_path):
    stream = io.StringIO()
    out = tmp_path / "bag"
    launcher = _launcher(
        [
            NodeEntry(name="talker", executable="python", arguments=(TALKER,)),
            NodeEntry(
                name="record",
                executable="seeknet_record",
                arguments=("-o", str(out), "camera/image_raw", "--discovery-period", "0.2"),
            ),
        ],
        stream,
    )
    with launcher:
        record = launcher.process("record")
        assert launcher.wait_until(lambda: "recording /camera/image_raw" in stream.getvalue(), 30)
        launcher.wait_until(lambda: False, 1.0)
        os.kill(record.pid, signal.SIGTERM)
        assert launcher.wait_until(lambda: record.returncode is not None, 15)
    assert record.returncode == 0
    assert bagmod.read_metadata(out / "metadata.yaml")["version"] == 9
    with bagmod.Bag(out) as bag:
        frames = [int(bag.deserialize(m).header.frame_id) for m in bag.messages()]
    assert len(frames) >= 5 and frames == list(range(frames[0], frames[0] + len(frames)))
