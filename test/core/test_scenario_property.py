"""Property: a generated scenario YAML is accepted, or refused naming the key (ScenarioError)."""

from hypothesis import example, given, HealthCheck, settings, strategies as st
from mrac_altitude.core import scenario as sc
import yaml

KEYS = list(sc.REQUIRED_KEYS) + list(sc.OPTIONAL_KEYS)
GOOD = {'duration': 2.0, 'rate_hz': 100.0, 'setpoint': [[0.0, 1.0]],
        'mass': [[0.0, 1.51]], 'disturbance': [[0.0, 0.0]]}

scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.text(max_size=5),
                    st.floats(allow_nan=True, allow_infinity=True),
                    st.integers(min_value=-10 ** 400, max_value=10 ** 400))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=12)
pairs = st.lists(st.lists(st.floats(min_value=-1.0, max_value=30.0), min_size=2, max_size=2),
                 min_size=1, max_size=4)


@st.composite
def documents(draw):
    """Draw a scenario mapping: the good one with some keys dropped, replaced or added."""
    doc = dict(GOOD)
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=3, unique=True)):
        doc[key] = draw(st.one_of(values, pairs))
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=2, unique=True)):
        doc.pop(key, None)
    if draw(st.booleans()):
        doc[draw(st.text(min_size=1, max_size=6))] = draw(values)
    return doc


def check(text: str, names) -> None:
    try:
        data = yaml.safe_load(text)
        sc.parse_scenario(data)
    except sc.ScenarioError as exc:
        msg = str(exc)
        assert any(str(k) in msg for k in list(names) + KEYS + ['scenario']), msg
    except yaml.YAMLError:
        pass          # load_scenario turns this into ScenarioError (tested below)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documents())
@example(dict(GOOD, duration=10 ** 400))
@example(dict(GOOD, mass=[[0.0, -(10 ** 400)]]))
def test_generated_scenarios_are_accepted_or_refused_naming_the_key(doc):
    check(yaml.safe_dump(doc), doc.keys())


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.text(max_size=60), values.map(yaml.safe_dump)))
def test_arbitrary_yaml_text_never_escapes_as_another_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp('y') / 's.yaml'
    path.write_bytes(text.encode('utf-8', errors='replace'))
    try:
        sc.load_scenario(path)
    except sc.ScenarioError as exc:
        assert str(path) in str(exc)
