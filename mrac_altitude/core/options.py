"""
Option groups of a scenario (``vehicle``, ``state_filter``, ``land_detector``, ...).

Each group is a frozen dataclass whose fields carry their unit, range and
meaning in ``dataclasses.field(metadata=...)`` (made by :func:`option`), so one
declaration gives the defaults, the validation and the documentation.
:func:`parse_options` turns a mapping from YAML into such a dataclass and
raises ``OptionError`` naming the key (``vehicle.tau``) on anything wrong.
"""

import dataclasses
from typing import Any, Mapping, Optional, Type, TypeVar

import numpy as np

T = TypeVar('T')


class OptionError(ValueError):
    """An option group that does not follow its schema; the message names the key."""


def option(default: float, unit: str, doc: str, minimum: Optional[float] = None,
           maximum: Optional[float] = None, exclusive_minimum: bool = False,
           integer: bool = False) -> Any:
    """Return a dataclass field with a default, unit, description and range."""
    return dataclasses.field(default=default, metadata={
        'unit': unit, 'doc': doc, 'minimum': minimum, 'maximum': maximum,
        'exclusive_minimum': exclusive_minimum, 'integer': integer})


def _check(key: str, value: Any, meta: Mapping) -> Any:
    if isinstance(value, bool):
        raise OptionError(f'{key}: must be a number, got {value!r}')
    if meta['integer']:
        if not isinstance(value, int):
            raise OptionError(f'{key}: must be an integer, got {value!r}')
        v = int(value)
    else:
        if not isinstance(value, (int, float)):
            raise OptionError(f'{key}: must be a number, got {value!r}')
        try:
            v = float(value)
        except OverflowError:
            raise OptionError(f'{key}: must be finite, got an integer of {len(str(value))} '
                              'digits') from None
        if not np.isfinite(v):
            raise OptionError(f'{key}: must be finite, got {value!r}')
    lo, hi = meta['minimum'], meta['maximum']
    if lo is not None and (v < lo or (meta['exclusive_minimum'] and v == lo)):
        relation = '>' if meta['exclusive_minimum'] else '>='
        raise OptionError(f'{key}: must be {relation} {lo:g}, got {value!r}')
    if hi is not None and v > hi:
        raise OptionError(f'{key}: must be <= {hi:g}, got {value!r}')
    return v


def check_mapping(key: str, value: Any, allowed) -> Mapping:
    """Return a scenario sub-section (None: empty) with only ``allowed`` keys; OptionError."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise OptionError(f'{key}: must be a mapping with keys {", ".join(allowed)}, '
                          f'got {value!r}')
    unknown = sorted(set(map(str, value)) - set(allowed))
    if unknown:
        raise OptionError(f'{key}.{unknown[0]}: unknown key; allowed: {", ".join(allowed)}')
    return value


def parse_options(key: str, data: Any, cls: Type[T]) -> T:
    """Validate a mapping into the option dataclass ``cls``; missing keys keep defaults."""
    if data is None:
        return cls()
    if not isinstance(data, Mapping):
        raise OptionError(f'{key}: must be a mapping of keys, got {data!r}')
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(map(str, data)) - set(fields))
    if unknown:
        raise OptionError(f'{key}: unknown key(s) {", ".join(unknown)}; allowed: '
                          f'{", ".join(fields)}')
    values = {name: _check(f'{key}.{name}', value, fields[name].metadata)
              for name, value in data.items()}
    instance = cls(**values)
    check = getattr(instance, 'check', None)
    if check is not None:
        problem = check()
        if problem:
            raise OptionError(f'{key}: {problem}')
    return instance


def options_to_dict(instance: Any) -> dict:
    """Plain dict of an option dataclass (for YAML)."""
    return dataclasses.asdict(instance)


def options_table(cls: Type) -> str:
    """Markdown table (key, default, unit, description) of an option dataclass."""
    rows = ['| key | default | unit | description |', '|---|---:|---|---|']
    for f in dataclasses.fields(cls):
        rows.append(f"| `{f.name}` | {f.default:g} | {f.metadata['unit']} | "
                    f"{f.metadata['doc']} |")
    return '\n'.join(rows)
