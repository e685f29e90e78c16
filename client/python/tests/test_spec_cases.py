"""tests/data/sweep_file_cases.json: the cases this reader and the C++ one
(client/sweep_file_test.cc, SweepFileTest.SharedCases) must both pass, word
for word."""

import json
import pathlib

import pytest
from google.protobuf import text_format

from clpsweep import _proto, spec

CASES = json.loads((pathlib.Path(__file__).parents[3] / "tests" / "data" /
                    "sweep_file_cases.json").read_text(encoding="utf-8"))["cases"]


@pytest.mark.parametrize("case", CASES, ids=[c["name"] for c in CASES])
def test_shared_case(case):
    pb2 = _proto.pb2()
    if "message" in case:
        got = spec.spec_from_dict(spec.parse_text(case["text"]))
        assert got == text_format.Parse(case["message"], pb2.SweepSpec())
        if "r_values" in case:
            # Exactly: each value the double nearest its decimal.
            assert spec.axis_values(got.r) == case["r_values"]
    else:
        with pytest.raises(ValueError) as e:
            spec.spec_from_dict(spec.parse_text(case["text"]))
        assert case["error"] in str(e.value)


def test_there_are_cases():
    assert len(CASES) >= 30
