"""Shared pieces of the sweep tests and the sweep report tests (imported by them; tests/ is
on the path through its conftest.py): a 2 s trajectory and tiny spec
files (a few runs of 0.05 s each), written into a test's folder."""

from __future__ import annotations

from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "data"
RIG = DATA / "rig.toml"

#: A short move (raise 0.1 rad and back in 2 s).
SHORT_TRAJECTORY = """[trajectory]
name = "short"
q0 = -0.2
dq = 0.1
vmax = 0.2
amax = 1.0
jmax = 10.0
t_up = 0.1
t_down = 1.0
t_end = 2.0
"""

#: A Sobol sweep of 4 base points over 3 parameters (one fixed): 20 runs in 5 chunks.
TINY_SPEC = """[sweep]
format = 1
name = "tiny"
design = "sobol"
samples = 4
seed = 3
chunk = 4
bootstrap = 99

[[scenario]]
trajectory = "short.toml"
controllers = ["offside"]

[parameters]
beta = {uniform = [0.7, 1.3]}
K = {uniform = [0.85, 1.15]}
payload = {uniform = [0.0, 25.0]}
Tc = {value = 30.0}
"""


def write_spec(folder: Path, text: str = TINY_SPEC, name: str = "spec.toml") -> Path:
    """``text`` as a spec file in ``folder``, with the short trajectory beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "short.toml").write_text(SHORT_TRAJECTORY)
    path = folder / name
    path.write_text(text)
    return path


def probe_spec(name: str = "probe", trajectory: str = "fast",
               parameters: str = "K1 = {uniform = [0.9, 1.1]}") -> str:
    """A two-run random sweep spec of one scenario (``offside``), one run per chunk: the
    CLI fault tests' probe."""
    return f"""[sweep]
format = 1
name = "{name}"
design = "random"
samples = 2
seed = 1
chunk = 1

[[scenario]]
trajectory = "{trajectory}"
controllers = ["offside"]

[parameters]
{parameters}
"""
