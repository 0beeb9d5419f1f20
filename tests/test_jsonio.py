"""The canonical JSON encoder (rctc.jsonio): sorted keys, NumPy to plain, non-finite rejected."""
import json

import numpy as np
import pytest

from rctc.jsonio import canonical_json, dumps, sha256_of, to_plain
from rctc.problem.config import paper_config


def test_numpy_becomes_plain_and_keys_sorted():
    obj = {"b": np.float64(0.1), "a": np.array([[1, 2], [3, 4]], dtype=np.int64), "c": (np.bool_(True), None)}
    assert canonical_json(obj) == '{"a":[[1,2],[3,4]],"b":0.1,"c":[true,null]}'
    plain = to_plain(obj)
    assert type(plain["b"]) is float and type(plain["a"][0][0]) is int and plain["c"] == [True, None]
    assert dumps(obj) == json.dumps(json.loads(canonical_json(obj)), sort_keys=True, indent=1)


@pytest.mark.parametrize("bad", [float("nan"), np.inf, np.array([1.0, -np.inf])])
def test_non_finite_is_an_error_naming_the_place(bad):
    with pytest.raises(ValueError, match=r"\$\.x"):
        canonical_json({"x": bad})


def test_unsupported_types_and_keys_are_errors():
    with pytest.raises(TypeError, match="set"):
        canonical_json({"x": {1, 2}})
    with pytest.raises(TypeError, match="key 1"):
        canonical_json({1: "a"})


def test_float_repr_round_trips_and_hash_is_stable():
    x = 437.98312332000001
    assert json.loads(canonical_json([x]))[0] == x
    assert sha256_of({"b": 1, "a": [0.1]}) == sha256_of({"a": [0.1], "b": 1})
    assert sha256_of({"a": [0.1]}) != sha256_of({"a": [0.1000000000000001]})


def test_paper_input_hash_unchanged():
    # the value recorded in the committed certificates (reports/certificates/*/certificate.json)
    want = "sha256:1268ade1599bea02a8a2e242c0ac1c5aa0c4f489f83681020ba03c7f35adc942"
    assert sha256_of(paper_config().resolved) == want
    assert paper_config().input_hash == want
