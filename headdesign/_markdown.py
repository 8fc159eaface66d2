"""Markdown pieces the report's sections are written with: numbers, tables, paths as the report shows them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path


def fmt(x: float, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def display_path(p) -> str:
    """A path as the report shows it: from the last ``studies`` folder on, so that the report
    does not depend on where the checkout lives."""
    parts = Path(p).parts
    if "studies" in parts:
        i = len(parts) - 1 - parts[::-1].index("studies")
        return Path(*parts[i:]).as_posix()
    return Path(p).name


def table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


@dataclass
class ReportPiece:
    """Markdown text and the figures it references (name -> matplotlib figure, or its PNG bytes
    once :meth:`rendered`)."""

    markdown: str
    figures: dict
    files: dict = None
    """Other outputs (path below the report folder -> text or bytes), e.g. a sweep's table."""

    def rendered(self, dpi: int = 130) -> "ReportPiece":
        """The same piece with every figure drawn to PNG bytes and closed (picklable: a worker
        of the report's pipeline draws its study's figures and sends the bytes)."""
        import io

        import matplotlib.pyplot as plt

        out = {}
        for name, fig in self.figures.items():
            if isinstance(fig, bytes):
                out[name] = fig
                continue
            buf = io.BytesIO()
            fig.savefig(buf, dpi=dpi, format="png", bbox_inches="tight")
            plt.close(fig)
            out[name] = buf.getvalue()
        return ReportPiece(self.markdown, out, self.files)


def decade(x: float) -> str:
    """The power of ten just above x (an agreement shown as a bound: its last digits are the
    optimizer's round-off, which another library version moves)."""
    return f"1e{math.floor(math.log10(x)) + 1:d}" if x > 0 else "1e-16"
