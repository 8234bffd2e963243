"""The loop's frozen records built without their constructor equal the constructor's."""

import dataclasses

from mrac_altitude.core.answers import AnswerRule, AppliedAnswer
from mrac_altitude.core.augmenter import AugmenterOutput, MracObaAugmenter
from mrac_altitude.core.design import make_design
from mrac_altitude.core.records import frozen_record
import numpy as np
import pytest


def _rebuilt(record):
    """Return the same record built by its class's own constructor (every field set on it)."""
    assert set(vars(record)) == {f.name for f in dataclasses.fields(record)}
    return type(record)(**{f.name: getattr(record, f.name) for f in dataclasses.fields(record)})


def test_a_frozen_record_is_the_constructors_record_and_stays_frozen():
    answer = frozen_record(AppliedAnswer, thrust_baseline=-14.8, thrust_adaptive=-0.2,
                           baseline_stamp_ns=4, adaptive_stamp_ns=4, baseline_stale=False,
                           adaptive_stale=False, adaptive_share=1.0, baseline_ahead=False)
    assert answer == _rebuilt(answer) == AppliedAnswer(-14.8, -0.2, 4, 4, False, False)
    assert hash(answer) == hash(AppliedAnswer(-14.8, -0.2, 4, 4, False, False))
    assert answer.paired and answer.source == 'pair'
    with pytest.raises(dataclasses.FrozenInstanceError):
        answer.thrust_adaptive = 0.0


def test_the_per_sample_records_carry_every_field():
    aug = MracObaAugmenter(make_design())
    y = np.array([-1.0, 0.0])
    aug.step(y, -14.8, 0.004)
    out = aug.step(y, -14.8, 0.004)
    assert type(out) is AugmenterOutput and out == _rebuilt(out)
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.thrust_adaptive = 1.0
    rule = AnswerRule()
    rule.publish(4)
    rule.offer_baseline(4, -14.8)
    rule.offer_adaptive(4, -0.2)
    applied = rule.select(4)
    assert applied == _rebuilt(applied) == AppliedAnswer(-14.8, -0.2, 4, 4, False, False)
