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


@pytest.mark.parametrize('content', [b'root:x:0:0:root:/root:/bin/bash\n', b'{"other": 1}',
                                     b'\xff\xfe\x00binary', b'\xef\xbb\xbf{"format": 1}', b''])
def test_a_file_that_is_not_ours_is_never_replaced_without_overwrite(tmp_path, content):
    path = tmp_path / 'passwd'
    path.write_bytes(content)
    with pytest.raises(WeightsFileError, match='not replacing it'):
        save_weights(path, W, 1)
    assert path.read_bytes() == content
    save_weights(path, W, 2, overwrite=True)        # said explicitly: replaced
    assert load_weights(path)[1] == 2
    save_weights(path, W, 3)                        # now ours: saved over without asking
    assert load_weights(path)[1] == 3


def test_a_directory_or_device_is_never_a_weights_file(tmp_path):
    (tmp_path / 'd').mkdir()
    for path in (tmp_path / 'd', '/dev/null'):
        with pytest.raises(WeightsFileError, match='not a regular file'):
            load_weights(path)
        with pytest.raises(WeightsFileError, match='not a regular file'):
            save_weights(path, W, 1, overwrite=True)
    assert (tmp_path / 'd').is_dir()


def test_a_huge_file_is_not_read(tmp_path):
    path = tmp_path / 'big.json'
    path.write_bytes(b' ' * 100_000)
    with pytest.raises(WeightsFileError, match='not a weights file'):
        load_weights(path)


class _Log:
    """Collects log lines."""

    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(text)

    warn = info


def test_warm_weights_says_what_it_did_with_the_file(tmp_path):
    from mrac_altitude.io.weights import save_weights, warm_weights
    log = _Log()
    assert warm_weights('', False, log) == (None, '') and log.lines == []
    assert warm_weights(str(tmp_path / 'none.json'), False, log) == (None, '')
    assert 'cold start' in log.lines[-1]
    good = tmp_path / 'w.json'
    save_weights(good, [1.0, 2.0, 3.0, 4.0, 5.0], 7)
    weights, refused = warm_weights(str(good), False, log)
    assert list(weights) == [1.0, 2.0, 3.0, 4.0, 5.0] and refused == ''
    foreign = tmp_path / 'passwd'
    foreign.write_text('root:x:0:0\n')
    weights, refused = warm_weights(str(foreign), False, log)
    assert weights is None and 'is not JSON' in refused and 'left untouched' in log.lines[-1]
    assert warm_weights(str(foreign), True, log) == (None, '')
    assert 'replaced at the first save' in log.lines[-1]
