"""Weights files round-trip and are checked on load."""

import json

import numpy as np
import pytest

from boidlab.core.errors import BoidlabError
from boidlab.features import get_feature_set
from boidlab.io.weights import WeightsFile, load_weights, save_weights


def test_round_trip(tmp_path):
    fs = get_feature_set("follow-v1")
    path = tmp_path / "w.json"
    save_weights(
        path, WeightsFile(fs, np.array([-1.5, -70.25]), n_updates=12, seed=4, config={"a": 1})
    )
    back = load_weights(path, features="follow-v1", task="follow")
    np.testing.assert_array_equal(back.weights, [-1.5, -70.25])
    assert back.n_updates == 12 and back.seed == 4 and back.config == {"a": 1}
    assert json.loads(path.read_text())["weights"] == {"leader_delta": -1.5, "too_close": -70.25}


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.pop("weights"), "has no 'weights' field"),
        (lambda d: d.update(format="other"), "is not a boidlab weights file"),
        (lambda d: d["weights"].pop("too_close"), "one weight for each of leader_delta, too_close"),
        (lambda d: d["weights"].update(too_close="x"), "not a number"),
    ],
)
def test_malformed_files_are_refused(tmp_path, edit, message):
    path = tmp_path / "w.json"
    save_weights(path, WeightsFile(get_feature_set("follow-v1"), np.array([1.0, 2.0]), 1, 0))
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    with pytest.raises(BoidlabError, match=message):
        load_weights(path)


def test_task_mismatch(tmp_path):
    path = tmp_path / "w.json"
    save_weights(path, WeightsFile(get_feature_set("follow-v1"), np.array([1.0, 2.0]), 1, 0))
    with pytest.raises(BoidlabError, match=r"holds a follow policy .* needs a flock policy"):
        load_weights(path, task="flock")
