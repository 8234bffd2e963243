"""Weights file: atomic save, strict load."""

import json
import os

from mrac_altitude.io.weights import load_weights, save_weights, WeightsFileError
import numpy as np
import pytest

W = [0.1, -2.0, 3.5, 0.04, -8.0]


def test_round_trip_and_no_temporary_left(tmp_path):
    path = tmp_path / 'sub' / 'w.json'
    save_weights(path, W, 123)
    save_weights(path, [2 * w for w in W], 456)
    weights, stamp = load_weights(path)
    np.testing.assert_array_equal(weights, [2 * w for w in W])
    assert stamp == 456
    assert os.listdir(path.parent) == ['w.json']


def test_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / 'w.json'
    save_weights(path, W, 1)

    def broken(src, dst):
        raise OSError('disk full')

    monkeypatch.setattr(os, 'replace', broken)
    with pytest.raises(OSError):
        save_weights(path, [9.0] * 5, 2)
    monkeypatch.undo()
    assert load_weights(path)[1] == 1
    assert os.listdir(tmp_path) == ['w.json']


def test_refuses_to_save_non_finite(tmp_path):
    with pytest.raises(WeightsFileError, match='finite'):
        save_weights(tmp_path / 'w.json', [float('nan')] + W[1:], 1)
    assert not (tmp_path / 'w.json').exists()


@pytest.mark.parametrize('text,match', [
    ('{not json', 'not JSON'),
    ('[1, 2]', 'not a'),
    ('{"format": "mrac_altitude/weights", "version": 2}', 'version'),
    ('{"format": "mrac_altitude/weights", "version": 1, "labels": ["a"]}', 'labels'),
    ('{"format": "mrac_altitude/weights", "version": 1, "labels": ["g","z","w","u_b","1"],'
     ' "weights": [1, 2, 3]}', '5 numbers'),
    ('{"format": "mrac_altitude/weights", "version": 1, "labels": ["g","z","w","u_b","1"],'
     ' "weights": [1, 2, 3, 4, true]}', '5 numbers'),
    ('{"format": "mrac_altitude/weights", "version": 1, "labels": ["g","z","w","u_b","1"],'
     ' "weights": [1, 2, 3, 4, 1e999]}', 'not finite'),
])
def test_bad_files_are_refused_with_the_reason(tmp_path, text, match):
    path = tmp_path / 'w.json'
    path.write_text(text)
    with pytest.raises(WeightsFileError, match=match):
        load_weights(path)


def test_missing_file(tmp_path):
    with pytest.raises(WeightsFileError, match='cannot read'):
        load_weights(tmp_path / 'none.json')
    data = json.loads(save_weights(tmp_path / 'x.json', W, 5).read_text())
    assert data['labels'] == ['g', 'z', 'w', 'u_b', '1']
