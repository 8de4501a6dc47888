"""The one writer and reader of weights files."""

import pytest
import torch

from matforge.errors import UserError
from matforge.io.weights import read_weights, state_tensors, sub_state, write_weights


def test_round_trip_with_prefixes_and_format(tmp_path):
    a, b = torch.nn.Linear(3, 2), torch.nn.Conv2d(1, 2, 3)
    path = write_weights(tmp_path / "w.safetensors", state_tensors({"a": a, "b": b}), {"format": "x/1", "k": "v"})
    tensors, meta = read_weights(path, what="test model", hint="make one", fmt="x/1")
    assert meta == {"format": "x/1", "k": "v"}
    c = torch.nn.Linear(3, 2)
    c.load_state_dict(sub_state(tensors, "a"))
    assert torch.equal(c.weight, a.weight)
    assert set(sub_state(tensors, "b")) == {"weight", "bias"}


def test_half_precision_loads_as_float(tmp_path):
    path = write_weights(tmp_path / "w.safetensors", {"w": torch.ones(2, dtype=torch.float16),
                                                       "i": torch.arange(3)}, {"format": "x/1"})
    tensors, _ = read_weights(path, what="m", hint="h", as_float=True)
    assert tensors["w"].dtype == torch.float32 and tensors["i"].dtype == torch.int64


def test_user_errors_name_the_problem_and_the_remedy(tmp_path):
    with pytest.raises(UserError, match=r"no test model at .*; make one"):
        read_weights(tmp_path / "absent.safetensors", what="test model", hint="make one")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"\x00" * 40)
    with pytest.raises(UserError, match=r"not a readable test model .*; make one"):
        read_weights(junk, what="test model", hint="make one")
    other = write_weights(tmp_path / "o.safetensors", {"w": torch.zeros(1)}, {"format": "y/2"})
    with pytest.raises(UserError, match=r"not a test model \(format 'y/2', expected 'x/1'\)"):
        read_weights(other, what="test model", hint="make one", fmt="x/1")
