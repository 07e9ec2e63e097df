"""``pvtool columns``: the skeleton of a channel map for a log whose channels are not
named as pvtool's signals (docs/rig-logs.md, "Channel maps"), printed to fill in and give
to ``pvtool identify --columns``."""

from __future__ import annotations

from pathlib import Path

from pvtool.commands import Output
from pvtool.identify.readers.skeleton import list_channels, skeleton_toml


def run_columns(log: Path) -> Output:
    """The skeleton TOML of ``log``'s channels as lines, the reader's notices (the
    encoding of a text log, title lines skipped, variables that are not channels) as
    notices; InputError when the file cannot be read as far as its channels."""
    listing = list_channels(log)
    return Output(lines=skeleton_toml(listing).splitlines(),
                  notices=[f"{log}: {n}" for n in listing.notices])
