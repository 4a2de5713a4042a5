"""``seeknet launch``: start the nodes of a YAML launch description as separate processes.

There is no ``ros2 launch`` in this environment, so this is a small launcher with the parts a
robot needs and nothing else:

- each entry of ``nodes`` becomes one child process: its executable (a console script in the
  venv's ``bin`` or on ``PATH``, or a path), its ``arguments``, then ``--ros-args`` with the
  parameter files, extra parameters, namespace, remappings, ``use_sim_time`` and log level;
- children run in their own process groups with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``;
  their stdout and stderr are merged, prefixed with ``[name]`` and interleaved line by line;
- a child that exits is restarted after ``respawn_delay`` if its entry says ``respawn: true``;
  a ``required`` child that exits stops the whole launch;
- on Ctrl-C or SIGTERM the children are stopped one by one in reverse start order: SIGINT, then
  SIGTERM after ``sigint_timeout``, then SIGKILL after ``sigterm_timeout``; the launcher waits for
  each, then removes the Fast DDS shared-memory files (``/dev/shm/fastrtps_*``, ``fastdds_*``)
  that its children had open and that no live process still uses (a SIGKILLed child leaves them).

Example (``config/launch/sim_single.yaml``)::

    sigint_timeout: 5.0
    nodes:
      - name: sim
        executable: seeknet_sim
        parameters: [../sim.yaml]      # relative to this file
      - name: robot_0/segmentation
        executable: seeknet_segmentation
        namespace: robot_0
        use_sim_time: true
        respawn: true
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TextIO

import yaml

from seeknet_core.config import ConfigError, from_dict, help_field, load_yaml

SHM_DIR = Path("/dev/shm")
SHM_PREFIXES = ("fastrtps_", "fastdds_")
_NAMESPACE_RE = re.compile(r"^/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")
_LOG_LEVELS = ("debug", "info", "warn", "error", "fatal")
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


@dataclass(frozen=True)
class NodeEntry:
    """One process of a launch description."""

    name: str = help_field("", "label used as log prefix and in messages; unique in the file")
    executable: str = help_field("", "console script (venv bin or PATH) or path to a program")
    arguments: tuple[str, ...] = help_field((), "arguments placed before --ros-args")
    parameters: tuple[str, ...] = help_field(
        (), "ROS parameter files (--params-file), relative to the launch file's directory"
    )
    params: dict[str, Any] = help_field({}, "extra parameters, -p name:=value")
    namespace: str = help_field("", "ROS namespace of the node, e.g. robot_0 ('' = root)")
    remappings: dict[str, str] = help_field({}, "remappings, from: to")
    use_sim_time: bool = help_field(False, "run the node on /clock time")
    log_level: str = help_field("", "rcutils log level (debug, info, warn, error, fatal)")
    env: dict[str, str] = help_field({}, "extra environment variables")
    respawn: bool = help_field(False, "restart the process whenever it exits")
    respawn_delay: float = help_field(1.0, "seconds between an exit and the restart")
    required: bool = help_field(False, "stop the whole launch when this process exits")


@dataclass(frozen=True)
class LaunchDescription:
    """A launch file: the processes and how long each gets to stop."""

    nodes: tuple[NodeEntry, ...] = help_field((), "processes, started in this order")
    sigint_timeout: float = help_field(5.0, "seconds to wait after SIGINT before SIGTERM")
    sigterm_timeout: float = help_field(3.0, "seconds to wait after SIGTERM before SIGKILL")


def load_launch_file(path: str | Path) -> tuple[LaunchDescription, Path]:
    """Parse and validate a launch file.

    Returns:
        The description and the directory that relative parameter files are resolved against.

    Raises:
        ConfigError: naming the file and the dotted path of the bad field.
    """
    path = Path(path)
    data = load_yaml(path)
    try:
        description = from_dict(LaunchDescription, data)
        validate(description, path.parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc
    return description, path.parent


def validate(description: LaunchDescription, base_dir: Path) -> None:
    """Check what the types alone cannot: names, executables, files, namespaces, timeouts."""
    if not description.nodes:
        raise ConfigError("nodes: the launch description starts no process")
    for key in ("sigint_timeout", "sigterm_timeout"):
        if getattr(description, key) <= 0.0:
            raise ConfigError(f"{key}: must be > 0 seconds, got {getattr(description, key)}")
    seen: set[str] = set()
    for i, node in enumerate(description.nodes):
        where = f"nodes[{i}]"
        if not node.executable:
            raise ConfigError(f"{where}.executable: required (a console script or a path)")
        if resolve_executable(node.executable, base_dir) is None:
            raise ConfigError(
                f"{where}.executable: {node.executable!r} not found in {_venv_bin()} or on PATH"
            )
        name = node.name or default_name(node)
        if name in seen:
            raise ConfigError(f"{where}.name: duplicate name {name!r}; give each entry a name")
        seen.add(name)
        for j, param_file in enumerate(node.parameters):
            if not (base_dir / param_file).is_file():
                raise ConfigError(
                    f"{where}.parameters[{j}]: no such file {param_file!r} in {base_dir}"
                )
        if node.namespace and not _NAMESPACE_RE.match(node.namespace):
            raise ConfigError(
                f"{where}.namespace: {node.namespace!r} is not a valid ROS namespace "
                "(letters, digits, underscores; segments start with a letter)"
            )
        for source, target in node.remappings.items():
            if not source or not isinstance(target, str) or not target:
                raise ConfigError(f"{where}.remappings.{source}: expected a non-empty target name")
        if node.log_level and node.log_level not in _LOG_LEVELS:
            raise ConfigError(
                f"{where}.log_level: expected one of {list(_LOG_LEVELS)}, got {node.log_level!r}"
            )
        if node.respawn_delay < 0.0:
            raise ConfigError(f"{where}.respawn_delay: must be >= 0 seconds")
        for key, value in node.env.items():
            if not isinstance(value, str):
                raise ConfigError(f"{where}.env.{key}: expected a string, got {value!r}")


def default_name(node: NodeEntry) -> str:
    """``namespace/executable`` when an entry has no name."""
    ns = node.namespace.strip("/")
    exe = Path(node.executable).name
    return f"{ns}/{exe}" if ns else exe


def _venv_bin() -> Path:
    return Path(sys.executable).parent


def resolve_executable(executable: str, base_dir: Path) -> str | None:
    """Absolute path of ``executable``: a path (relative to ``base_dir``) or a name to look up."""
    if "/" in executable:
        path = Path(executable)
        path = path if path.is_absolute() else base_dir / path
        # absolute(), not resolve(): a venv python is a symlink that must stay the venv one
        return str(path.absolute()) if os.access(path, os.X_OK) and path.is_file() else None
    search = os.pathsep.join([str(_venv_bin()), os.environ.get("PATH", "")])
    return shutil.which(executable, path=search)


def format_param_value(value: Any) -> str:
    """A parameter value as rcl parses it from ``-p name:=value`` (YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        # A string that YAML would read as another type (e.g. "1", "true") is quoted.
        return (
            value
            if yaml.safe_load(value) == value and value.strip() == value
            else json.dumps(value)
        )
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    raise ConfigError(f"parameter value {value!r}: expected a bool, number, string or list")


def node_command(node: NodeEntry, base_dir: Path) -> list[str]:
    """The argv that starts ``node``: executable, arguments, then ``--ros-args ...``."""
    executable = resolve_executable(node.executable, base_dir)
    if executable is None:
        raise ConfigError(f"{node.executable!r}: not found in {_venv_bin()} or on PATH")
    ros_args: list[str] = []
    if node.namespace:
        ros_args += ["-r", f"__ns:=/{node.namespace.strip('/')}"]
    for source, target in node.remappings.items():
        ros_args += ["-r", f"{source}:={target}"]
    for param_file in node.parameters:
        ros_args += ["--params-file", str((base_dir / param_file).resolve())]
    if node.use_sim_time:
        ros_args += ["-p", "use_sim_time:=true"]
    for key, value in node.params.items():
        ros_args += ["-p", f"{key}:={format_param_value(value)}"]
    if node.log_level:
        ros_args += ["--log-level", node.log_level]
    command = [executable, *node.arguments]
    return [*command, "--ros-args", *ros_args] if ros_args else command


def child_environment(node: NodeEntry) -> dict[str, str]:
    """The launcher's environment, the entry's ``env``, DDS forced onto loopback."""
    env = dict(os.environ)
    env.update(node.env)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


# ---------------------------------------------------------------- Fast DDS shared memory files


def _shm_names_of(pid: int) -> set[str]:
    """Names of the Fast DDS files in /dev/shm that process ``pid`` maps or holds open."""
    names: set[str] = set()
    proc = Path(f"/proc/{pid}")
    try:
        for line in (proc / "maps").read_text().splitlines():
            path = line.rsplit(None, 1)[-1] if "/dev/shm/" in line else ""
            if path.startswith("/dev/shm/"):
                names.add(path[len("/dev/shm/") :])
        for fd in (proc / "fd").iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("/dev/shm/"):
                names.add(target[len("/dev/shm/") :])
    except OSError:
        return set()
    return {name for name in names if name.startswith(SHM_PREFIXES)}


def _shm_names_in_use() -> set[str]:
    names: set[str] = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            names |= _shm_names_of(int(entry.name))
    return names


def remove_stale_shm(candidates: set[str]) -> list[str]:
    """Delete those of ``candidates`` (and their lock/mutex companions) that no process uses.

    ``candidates`` are file names in /dev/shm seen open by this launcher's children. A segment
    ``X`` comes with a lock file ``X_el``; a port segment ``fastrtps_portN`` also with the named
    semaphore ``sem.fastrtps_portN_mutex``. A file still mapped or open by any live process
    (another session's included) is kept.

    Returns:
        The names removed.
    """
    bases = {name[: -len("_el")] if name.endswith("_el") else name for name in candidates}
    in_use = _shm_names_in_use()
    removed = []
    for base in sorted(bases):
        if base in in_use or f"{base}_el" in in_use:
            continue
        for name in (base, f"{base}_el", f"sem.{base}_mutex"):
            try:
                (SHM_DIR / name).unlink()
                removed.append(name)
            except FileNotFoundError:
                pass
            except OSError:
                continue
    return removed


# ---------------------------------------------------------------- processes


class _Output:
    """Line-interleaved, prefixed output shared by all children's reader threads."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.lock = threading.Lock()

    def write(self, prefix: str, line: str) -> None:
        with self.lock:
            self.stream.write(f"[{prefix}] {line.rstrip()}\n")
            self.stream.flush()


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM if the launcher dies without stopping us (Linux)."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


class NodeProcess:
    """One child: its command, its live ``Popen``, restarts and the shm files it used."""

    def __init__(self, name: str, entry: NodeEntry, command: list[str]) -> None:
        self.name = name
        self.entry = entry
        self.command = command
        self.popen: subprocess.Popen[bytes] | None = None
        self.reader: threading.Thread | None = None
        self.starts = 0
        self.restart_at: float | None = None
        self.returncode: int | None = None
        self.shm_names: set[str] = set()
        self.started_at = 0.0

    @property
    def pid(self) -> int | None:
        return self.popen.pid if self.popen is not None else None

    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    def start(self, output: _Output) -> None:
        self.popen = subprocess.Popen(
            self.command,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=child_environment(self.entry),
            start_new_session=True,  # a terminal Ctrl-C reaches the launcher only
            preexec_fn=_die_with_parent,
        )
        self.starts += 1
        self.started_at = time.monotonic()
        self.returncode = None
        self.restart_at = None
        self.reader = threading.Thread(
            target=self._pump, args=(self.popen, output), name=f"log-{self.name}", daemon=True
        )
        self.reader.start()
        output.write(
            "launch", f"started {self.name} (pid {self.popen.pid}): {' '.join(self.command)}"
        )

    def _pump(self, popen: subprocess.Popen[bytes], output: _Output) -> None:
        assert popen.stdout is not None
        for raw in iter(popen.stdout.readline, b""):
            output.write(self.name, raw.decode(errors="replace"))
        popen.stdout.close()

    def record_shm(self) -> None:
        if self.alive():
            assert self.popen is not None
            self.shm_names |= _shm_names_of(self.popen.pid)

    def signal(self, sig: int) -> None:
        if self.alive():
            assert self.popen is not None
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the exit; True when it has exited."""
        if self.popen is None:
            return True
        try:
            self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return False
        return True

    def join_reader(self) -> None:
        if self.reader is not None:
            self.reader.join(timeout=2.0)


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


class Launcher:
    """Runs a :class:`LaunchDescription`: start, supervise (respawn), stop in reverse order.

    Usable from code (the demo, tests, benchmarks) as a context manager::

        with Launcher(description, base_dir) as launcher:
            launcher.wait_until(lambda: ..., timeout=30)
    """

    def __init__(
        self,
        description: LaunchDescription,
        base_dir: Path,
        stream: TextIO | None = None,
    ) -> None:
        validate(description, base_dir)
        self.description = description
        self.output = _Output(stream if stream is not None else sys.stdout)
        self.processes = [
            NodeProcess(entry.name or default_name(entry), entry, node_command(entry, base_dir))
            for entry in description.nodes
        ]
        self.stopping = False
        self.failed: str | None = None
        self._last_shm_scan = 0.0

    def __enter__(self) -> Launcher:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def process(self, name: str) -> NodeProcess:
        for proc in self.processes:
            if proc.name == name:
                return proc
        raise KeyError(f"no process named {name!r} (have: {[p.name for p in self.processes]})")

    def start(self) -> None:
        for proc in self.processes:
            proc.start(self.output)

    def poll(self) -> bool:
        """Supervise once: report exits, respawn, track shm files. False once it is over."""
        now = time.monotonic()
        scan = now - self._last_shm_scan > 1.0
        for proc in self.processes:
            if proc.alive():
                # Fast DDS creates its files during the first second; look early, then every 1 s.
                if scan or now - proc.started_at < 1.5:
                    proc.record_shm()
                continue
            if proc.popen is not None and proc.returncode is None:
                proc.returncode = proc.popen.returncode
                proc.join_reader()
                self.output.write("launch", f"{proc.name} {_describe_exit(proc.returncode)}")
                remove_stale_shm(proc.shm_names)
                if self.stopping:
                    continue
                if proc.entry.respawn:
                    proc.restart_at = now + proc.entry.respawn_delay
                elif proc.entry.required:
                    self.failed = proc.name
            if proc.restart_at is not None and now >= proc.restart_at and not self.stopping:
                self.output.write("launch", f"respawning {proc.name}")
                proc.start(self.output)
        if scan:
            self._last_shm_scan = now
        if self.failed is not None:
            return False
        return any(p.alive() or p.restart_at is not None for p in self.processes)

    def wait_until(self, condition: Any, timeout: float, period: float = 0.05) -> bool:
        """Supervise until ``condition()`` holds or ``timeout`` seconds pass."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.poll()
            if condition():
                return True
            time.sleep(period)
        return bool(condition())

    def stop(self) -> None:
        """Stop every child in reverse order (SIGINT, SIGTERM, SIGKILL) and clean up shm files.

        Each exit is reported when it has happened (those before the stop first), not after
        all of them.
        """
        self.stopping = True
        for proc in self.processes:
            proc.record_shm()
            proc.restart_at = None
        self.poll()
        for proc in reversed(self.processes):
            if not proc.alive():
                continue
            for sig, timeout in (
                (signal.SIGINT, self.description.sigint_timeout),
                (signal.SIGTERM, self.description.sigterm_timeout),
                (signal.SIGKILL, 5.0),
            ):
                proc.signal(sig)
                if proc.wait(timeout):
                    break
                self.output.write(
                    "launch", f"{proc.name} still running {timeout:g} s after {sig.name}"
                )
            self.poll()
        self.poll()
        stale = set().union(*(p.shm_names for p in self.processes))
        removed = remove_stale_shm(stale)
        if removed:
            self.output.write("launch", f"removed stale shared memory: {' '.join(removed)}")

    def run(self) -> int:
        """Start, supervise until Ctrl-C/SIGTERM or a required exit, stop. Returns an exit code."""
        stop_requested = threading.Event()

        def request_stop(signum: int, _frame: object) -> None:
            self.output.write("launch", f"{signal.Signals(signum).name}: stopping all processes")
            stop_requested.set()

        previous = {
            sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)
        }
        try:
            self.start()
            while not stop_requested.wait(0.1):
                if not self.poll():
                    break
        finally:
            self.stop()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        if self.failed is not None:
            self.output.write("launch", f"required process {self.failed} exited")
            return 1
        return 0


def with_nodes(description: LaunchDescription, *entries: NodeEntry) -> LaunchDescription:
    """A copy of ``description`` with ``entries`` appended (e.g. a recorder)."""
    return replace(description, nodes=(*description.nodes, *entries))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="YAML launch description (see config/launch/)")
    parser.add_argument(
        "--dry-run", action="store_true", help="print each process's command line and exit"
    )


def run(args: argparse.Namespace) -> int:
    description, base_dir = load_launch_file(args.file)
    launcher = Launcher(description, base_dir)
    if args.dry_run:
        for proc in launcher.processes:
            print(f"{proc.name}: {' '.join(proc.command)}")
        return 0
    return launcher.run()
