"""pvtool: identification, ARC coordinate control and energy reports for programmable valves."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("pvtool")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+src"
