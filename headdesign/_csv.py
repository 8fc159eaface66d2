"""Strict numeric CSV tables: every error names the file, the column and the sample."""

from __future__ import annotations

import math
import re

import numpy as np

from .errors import InputError


_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
"""A decimal number (``12``, ``-0.5``, ``1e-3``), or a non-finite word (refused as such): never
Python's other notations (``1_0``, full-width digits), which a spreadsheet never writes."""


def numeric_rows(path, header: list[str], rows: list[list[str]], cls: type[InputError] = InputError,
                 ranges: dict | None = None) -> np.ndarray:
    """The samples below a header as floats, (n, columns): each row as long as the header,
    each cell a finite number, in its column's physical range where ``ranges`` gives one
    (``{column: headdesign._ranges.Range}``); the first bad cell is an error naming its column
    and sample."""
    data = np.empty((len(rows), len(header)))
    within = [(ranges or {}).get(h) for h in header]
    for n, r in enumerate(rows):
        if len(r) != len(header):
            raise cls(path, "line", f"sample {n + 1}: {len(r)} values for the {len(header)} columns of the header")
        for k, x in enumerate(r):
            try:
                if not _NUMBER.fullmatch(x.strip()):
                    raise ValueError
                data[n, k] = float(x)
            except ValueError:
                raise cls(path, header[k], f"sample {n + 1}: not a number: {x!r}") from None
            if not math.isfinite(data[n, k]):
                raise cls(path, header[k], f"sample {n + 1}: must be finite, got {x!r}")
            if within[k] is not None and data[n, k] not in within[k]:
                raise cls(path, header[k], f"sample {n + 1}: {within[k].reason(data[n, k])}")
    return data
