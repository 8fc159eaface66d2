"""Strict, typed reading of TOML tables: every error names the file and the field."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from ._ranges import Range
from .errors import DesignError, InputError


def read_toml(path: Path, cls: type[InputError] = DesignError) -> dict:
    try:
        with open(path, "rb") as f:  # a UTF-8 byte-order mark (an editor's) is no statement
            return tomllib.loads(f.read().decode("utf-8-sig"))
    except FileNotFoundError:
        raise cls(path, "", "file not found") from None
    except IsADirectoryError:
        raise cls(path, "", "is a directory, not a TOML file") from None
    except tomllib.TOMLDecodeError as e:
        raise cls(path, "", f"TOML syntax error: {e}") from None
    except UnicodeDecodeError as e:
        raise cls(path, "", f"not UTF-8 text: {e}") from None
    except OSError as e:  # not a folder on the way, no permission, an I/O error ...
        raise cls(path, "", f"cannot read: {e.strerror or e}") from None


def _finite(v, err) -> float:
    """``v`` as a finite float; a TOML integer too large for one (400 digits) is an error too."""
    try:
        f = float(v)
    except OverflowError:
        raise err(f"too large: a number of {len(str(abs(int(v))))} digits") from None
    if not math.isfinite(f):
        raise err(f"must be finite, got {v}")
    return f


def _short(v) -> str:
    t = repr(v)
    return t if len(t) <= 120 else t[:117] + "..."


class Reader:
    """Typed, strict access to one TOML table; every error names file and field."""

    _REQUIRED = object()

    def __init__(self, file, table: dict, prefix: str = "", cls: type[InputError] = DesignError):
        self.file, self.t, self.prefix, self.cls = file, table, prefix, cls

    def err(self, key, reason):
        return self.cls(self.file, f"{self.prefix}{key}", reason)

    def allow(self, keys: set[str]):
        for k in self.t:
            if k not in keys:
                raise self.err(k, f"unknown field; expected one of {', '.join(sorted(keys))}")

    def _absent(self, key, default) -> bool:
        """True when ``key`` is absent and has a default (returned as is, unchecked)."""
        if key in self.t:
            return False
        if default is self._REQUIRED:
            raise self.err(key, "missing")
        return True

    def float(self, key, default=_REQUIRED, *, within: Range | None = None) -> float:
        """A finite number; with ``within``, in that physical range (a default is returned as
        is, unchecked)."""
        if self._absent(key, default):
            return default
        v = self.t[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.err(key, f"must be a number, got {v!r}")
        f = _finite(v, lambda reason: self.err(key, reason))
        if within is not None and f not in within:
            raise self.err(key, within.reason(v))
        return f

    def int(self, key, default=_REQUIRED, *, within: Range | None = None) -> int:
        """An integer of at most 63 bits; with ``within``, in that range."""
        if self._absent(key, default):
            return default
        v = self.t[key]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(key, f"must be an integer, got {v!r}")
        if abs(v) >= 2**63:
            raise self.err(key, f"must be an integer of at most 63 bits, got one of {len(str(abs(v)))} digits")
        if within is not None and v not in within:
            raise self.err(key, within.reason(v))
        return v

    def str(self, key, default=_REQUIRED) -> str:
        if self._absent(key, default):
            return default
        v = self.t[key]
        if not isinstance(v, str):
            raise self.err(key, f"must be a string, got {v!r}")
        return v

    def vector(self, key, n: int | None, default=_REQUIRED, *, within: Range | None = None,
               max_len: int = 100_000) -> tuple[float, ...]:
        """A list of ``n`` finite numbers (any number up to ``max_len`` when ``n`` is None);
        with ``within``, each in that range (the error names the element, ``key[i]``)."""
        if self._absent(key, default):
            return tuple(default)
        v = self.t[key]
        if not isinstance(v, list) or (n is not None and len(v) != n):
            raise self.err(key, f"must be a list of {n if n is not None else 'finite'} numbers, got {_short(v)}")
        if len(v) > max_len:
            raise self.err(key, f"at most {max_len:,} numbers, got {len(v):,}")
        out = []
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise self.err(f"{key}[{i}]", f"must be a number, got {x!r}")
            f = _finite(x, lambda reason: self.err(f"{key}[{i}]", reason))
            if within is not None and f not in within:
                raise self.err(f"{key}[{i}]", within.reason(x))
            out.append(f)
        return tuple(out)

    def existing_file(self, key, what: str, relative_to: str | None = None) -> Path:
        """A path field, relative to the file being read (never to the current folder), that
        must name an existing file; the error says ``"<what> <path> not found"`` (and, when
        given, what it was looked for relative to)."""
        p = Path(self.file).parent / self.str(key)
        if not p.is_file():
            where = f" (relative to {relative_to})" if relative_to else ""
            raise self.err(key, f"{what} {p} not found{where}")
        return p

    def table(self, key, default=_REQUIRED) -> dict:
        if self._absent(key, default):
            return default
        v = self.t[key]
        if not isinstance(v, dict):
            raise self.err(key, "must be a table")
        return v


def open_versioned(path, cls: type[InputError], allowed: set[str], version: int = 1):
    """Read a TOML file whose ``schema_version`` must be ``version`` and whose top-level keys
    must be in ``allowed``; returns (document, Reader)."""
    doc = read_toml(path, cls)
    r = Reader(path, doc, "", cls)
    r.allow(allowed | {"schema_version"})
    if r.int("schema_version") != version:
        raise cls(path, "schema_version", f"unsupported version; this headdesign reads {version}")
    return doc, r


def read_study_head(path, kinds, cls: type[InputError]) -> tuple[str, dict]:
    """(kind, document) of a study file: ``schema_version = 1`` and a ``kind`` among ``kinds``,
    nothing else checked. The one check of a study file's head, for the registry of kinds and
    for a command that refuses another kind before it imports the stages."""
    doc = read_toml(path, cls)
    r = Reader(path, doc, "", cls)
    version = r.int("schema_version")
    if version != 1:
        raise cls(path, "schema_version", f"unsupported version {version}; this headdesign reads 1")
    kind = r.str("kind")
    if kind not in kinds:
        raise cls(path, "kind", f"unknown study kind {kind!r}; expected one of {', '.join(kinds)}")
    return kind, doc
