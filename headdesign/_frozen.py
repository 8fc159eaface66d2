"""Read-only containers for frozen dataclasses: a frozen dataclass that holds a dict or an array
is not frozen. :func:`freeze_fields` (called from ``__post_init__``) makes every dict field a
:class:`FrozenDict`, every list a tuple and every array a read-only copy, recursively."""

from __future__ import annotations

import dataclasses

import numpy as np


class FrozenDict(dict):
    """A dict that refuses to change after it is made (a dict still: JSON, ``**``, ``==``,
    pickling work as for any dict)."""

    def _refuse(self, *args, **kwargs):
        raise TypeError(f"{type(self).__name__} is read-only; copy it with dict(...) to change it")

    __setitem__ = __delitem__ = __ior__ = clear = pop = popitem = setdefault = update = _refuse

    def __hash__(self):
        return hash(frozenset(self.items()))

    def __reduce__(self):
        return (FrozenDict, (dict(self),))

    def __repr__(self):
        return f"FrozenDict({dict.__repr__(self)})"


def freeze(value):
    """A read-only version of ``value``: dicts, lists and arrays, and what they hold."""
    if isinstance(value, FrozenDict):
        return value
    if isinstance(value, dict):
        return FrozenDict({k: freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)) and not hasattr(value, "_fields"):
        return tuple(freeze(v) for v in value)
    if isinstance(value, np.ndarray):
        if not value.flags.writeable:
            return value
        out = value.copy()
        out.setflags(write=False)
        return out
    return value


def freeze_fields(obj) -> None:
    """Replace every field of the frozen dataclass ``obj`` by its :func:`freeze`."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        frozen = freeze(value)
        if frozen is not value:
            object.__setattr__(obj, f.name, frozen)
