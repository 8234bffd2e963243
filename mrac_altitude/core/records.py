"""Frozen per-sample records built cheaply: the loop builds one or two per sample."""

from typing import Type, TypeVar

T = TypeVar('T')


def frozen_record(cls: Type[T], **values) -> T:
    """
    Return a frozen dataclass instance of ``cls`` with every field given in ``values``.

    The instance the constructor would build (equal, hashable, still frozen),
    without the frozen ``__init__``'s one ``object.__setattr__`` per field (about
    1.5 us for ten fields, a few percent of a sample of ``simulate``).  Every field
    must be given (defaults are not applied) and nothing is validated: for the
    loop's own records only.
    """
    out = object.__new__(cls)
    out.__dict__.update(values)
    return out
