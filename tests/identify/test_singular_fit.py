"""A singular system met by the fit is bad input, not an internal failure: numpy's
LinAlgError becomes a one-line InputError (exit 2) naming the logs and the likely causes
(docs/rig-logs.md, "Units that fit the rig")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pvtool.errors import InputError
from pvtool.identify.pipeline import singular_as_input_error


def test_linalg_error_in_the_fit_is_an_input_error():
    with pytest.raises(InputError) as info, singular_as_input_error(
            [Path("/logs/rig_1.tdms"), Path("/logs/rig_2.tdms")]):
        np.linalg.inv(np.zeros((2, 2)))
    message = str(info.value)
    assert info.value.exit_code == 2 and "\n" not in message
    assert message.startswith("rig_1.tdms, rig_2.tdms: the fit's equations are singular "
                              "(Singular matrix)")
    assert "a channel in the wrong unit" in message


def test_other_errors_pass_through():
    with pytest.raises(ZeroDivisionError), singular_as_input_error([Path("a.csv")]):
        _ = 1 / 0
