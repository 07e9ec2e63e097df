"""Fixtures of the CLI fault tests: a real small filesystem (a disk that fills up, on the
shared tmpfs fixture of tests/conftest.py) and the real command line in its own process,
with a time limit."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest


@pytest.fixture
def small_disk(tmpfs: Callable[[str, str], Path]) -> Path:
    """A 200 KB tmpfs: a disk that fills up."""
    return tmpfs("disk", "size=200k,mode=755")


@dataclass(frozen=True)
class CliRun:
    """A finished ``pvtool`` process: exit code and its output."""

    returncode: int
    stdout: str
    stderr: str

    def error(self) -> str:
        """The one line on stderr of a refused run (no traceback, nothing else)."""
        assert "Traceback" not in self.stderr, self.stderr
        lines = self.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), self.stderr
        return lines[0]


def _memory_limit(limit: int | None):
    if limit is None:
        return None

    def set_limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    return set_limit


@pytest.fixture
def pvtool() -> Callable[..., CliRun]:
    """Run the real ``pvtool`` command line in a new process: ``pvtool(*args,
    timeout=60, env=None, memory=None)``, ``env`` added to this process's environment,
    ``memory`` an address-space limit in bytes (a run that would grow without bound fails
    instead of swapping the machine). A run over ``timeout`` seconds fails the test: a
    hang is a defect."""
    def run(*args: str | Path, timeout: float = 60.0, env: dict[str, str] | None = None,
            memory: int | None = None) -> CliRun:
        res = subprocess.run([sys.executable, "-m", "pvtool.cli", *map(str, args)],
                             env={**os.environ, **(env or {})}, capture_output=True,
                             text=True, timeout=timeout, preexec_fn=_memory_limit(memory))
        return CliRun(res.returncode, res.stdout, res.stderr)

    return run


@pytest.fixture(scope="module")
def short_log(tmp_path_factory) -> Path:
    """A 5 s synthetic rig log (25 kg, from q0 = -0.2 rad) of the bundled rigs."""
    from pvtool.model.rigfile import load_rig
    from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

    data = Path(__file__).resolve().parents[2] / "data"
    out = tmp_path_factory.mktemp("short")
    (path,) = synthesize_logs(load_rig(data / "rig.toml"), load_rig(data / "truth.toml"),
                              out, SynthSettings(specs=(LogSpec("short.csv.gz", 5.0, 25.0,
                                                                q0=-0.2),)))
    return path
