"""
The package's one YAML reader for scenarios and campaign specs (ROS-free).

``yaml.safe_load`` with four rules for input from anywhere:

* aliases (``*name``) are refused: every value is written out, so a small
  file cannot expand into a huge one (a "billion laughs" spec);
* nesting deeper than ``MAX_DEPTH`` levels is refused, naming the key where
  it happens (no schema of the package goes deeper than 5);
* ``1e-9`` and ``1E9`` (no dot) are numbers, as in JSON; plain YAML 1.1
  reads them as strings;
* a file that is not UTF-8 text, or YAML with a syntax error, is one line
  naming the file, the line and the column.

Errors are ``YamlInputError`` (a ValueError) with a one-line message.
"""

from pathlib import Path
import re
from typing import Any, List, Union

import yaml

MAX_DEPTH = 12
"""Deepest nesting of mappings and lists accepted (the schemas need at most 5)."""
MAX_BYTES = 16 * 1024 * 1024
"""Largest YAML file read (bytes): a scenario or spec is a few kB."""


class YamlInputError(ValueError):
    """YAML that cannot be used; the one-line message says where and why."""


class _Loader(yaml.SafeLoader):
    """SafeLoader without aliases, with a depth limit and JSON-style exponents."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._keys: List[str] = []

    def compose_node(self, parent, index):  # noqa: D102 - yaml.composer.Composer's
        if isinstance(index, yaml.ScalarNode):
            label = str(index.value)
        elif isinstance(index, int):
            label = f'[{index}]'
        else:
            label = '(key)'
        self._keys.append(label)
        try:
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise YamlInputError(f'{self._where()}: YAML aliases (*{event.anchor}, line '
                                     f'{event.start_mark.line + 1}) are not accepted; '
                                     'write the value out')
            if len(self._keys) > MAX_DEPTH:
                raise YamlInputError(f'{self._where()}: nested deeper than {MAX_DEPTH} '
                                     'levels; no key of the schema goes that deep')
            return super().compose_node(parent, index)
        finally:
            self._keys.pop()

    def _where(self) -> str:
        text = ''
        for key in self._keys[1:]:
            text += key if key.startswith('[') or not text else f'.{key}'
        return text or 'top level'


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float', re.compile(r'^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$'),
    list('-+0123456789'))


def _one_line(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, 'problem_mark', None)
    problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
    where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
    context = getattr(exc, 'context', None)
    return f'{problem}{where}' + (f' ({context})' if context else '')


def parse_yaml(text: str, what: str = 'YAML') -> Any:
    """Parse YAML text under the rules above; YamlInputError (one line, prefixed ``what``)."""
    loader = None
    try:
        loader = _Loader(text)
        return loader.get_single_data()
    except YamlInputError as exc:
        raise YamlInputError(f'{what}: {exc}') from None
    except yaml.YAMLError as exc:
        raise YamlInputError(f'{what}: not valid YAML: {_one_line(exc)}') from None
    except RecursionError:
        raise YamlInputError(f'{what}: nested too deeply') from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml(path: Union[str, Path]) -> Any:
    """Read a UTF-8 (optionally BOM-prefixed) YAML file; YamlInputError naming the file."""
    path = Path(path)
    try:
        with path.open('rb') as fh:
            raw = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise YamlInputError(f'{path}: cannot be read: {exc.strerror or exc}') from None
    if len(raw) > MAX_BYTES:
        raise YamlInputError(f'{path}: larger than {MAX_BYTES} bytes; not a scenario or spec')
    try:
        text = raw.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        raise YamlInputError(f'{path}: not UTF-8 text (byte {exc.start}: {exc.reason})') \
            from None
    if '\x00' in text:
        raise YamlInputError(f'{path}: binary data (a NUL byte), not YAML text')
    return parse_yaml(text, str(path))
