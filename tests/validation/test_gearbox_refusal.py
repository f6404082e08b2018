"""One rule says what the seed's arm accepts as a gearbox; the validator raises it, the report prints it."""

import numpy as np
import pytest

from mrid.exceptions import ExtrapolationError, InputError
from mrid.models import BoucWen
from mrid.report import _validation_skip_reason
from mrid.tables import ParameterTable, seed_table
from mrid.validation.plant import gearbox_grid, gearbox_refusal


def _like_seed(**changes):
    t = seed_table()
    args = dict(kind=t.kind, method=t.method)
    args.update(changes)
    return ParameterTable("bouc-wen", t.currents, t.values, **args)


def _cases():
    seed = seed_table()
    bingham = ParameterTable("bingham", [0.0, 1.0], {"f_c": [1.0, 2.0], "c0": [0.1, 0.2], "f0": [0.0, 0.0],
                                                    "v_smooth": [0.0, 0.0]})
    narrow = ParameterTable("bouc-wen", seed.currents[2:], {n: v[2:] for n, v in seed.values.items()})
    return [
        (bingham, InputError, "models the seed's gearbox with Bouc-Wen .*this table is a bingham table"),
        (_like_seed(kind="linear"), InputError, "needs a rotary gearbox .*got a linear \\(force\\) table"),
        (seed.with_values({"n": np.full(seed.currents.size, 3.0)}), InputError, "needs n = 2"),
        (narrow, ExtrapolationError, r"controller currents \[0, 1\] A lie outside the table's range"),
        ("a table", InputError, "must be a ParameterTable or a BoucWen model, got str"),
    ]


@pytest.mark.parametrize(("gearbox", "error", "message"), _cases())
def test_validator_and_report_refuse_alike(gearbox, error, message):
    refusal = gearbox_refusal(gearbox)
    assert type(refusal) is error
    with pytest.raises(error, match=message):
        gearbox_grid(gearbox, (0.0, 1.0))
    if isinstance(gearbox, ParameterTable):
        assert _validation_skip_reason(gearbox) == str(refusal)


def test_what_the_arm_accepts():
    seed = seed_table()
    assert gearbox_refusal(seed) is None and _validation_skip_reason(seed) is None
    assert gearbox_refusal(BoucWen(alpha=500.0, c=1.0, A=1.0, beta=1.0, gamma=1.0, n=2.0)) is None
    narrow = ParameterTable("bouc-wen", seed.currents[2:], {n: v[2:] for n, v in seed.values.items()})
    assert gearbox_refusal(narrow, clamp=True) is None  # clamped to the table's ends
    assert gearbox_refusal(narrow, (float(seed.currents[2]), 1.0)) is None
