"""A sweep's table, columnar: its columns, written chunk by chunk as Parquet (pyarrow) or CSV,
and read back as a pandas DataFrame.

One row per (design point, servo choice), SI, each column named with its unit
(``min_clearance_mm``, in mm, is the one column not in SI: a clearance reads in mm). A skipped
point's metrics are NaN and its ``status`` says why. Parquet keeps every float bit for bit;
the CSV writes the same columns (floats in their shortest exact decimal form, ``feasible`` as
0/1). Memory is one chunk's, whatever the sweep's size: each chunk is a row group.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FORMATS = {".parquet": "parquet", ".csv": "csv"}
"""Table formats by file suffix."""


def table_format(name: str) -> str:
    """The format of a table file by its suffix."""
    return FORMATS[Path(name).suffix]


PER_JOINT_DESIGN = ("load_mass_kg", "com_distance_m")
PER_JOINT_SERVO = ("peak_torque_Nm", "rms_torque_Nm", "torque_speed_use")


def column_names(axes: tuple[str, ...], joints: tuple[str, ...]) -> list[str]:
    """The table's columns, in order."""
    return (["point", "servo", "status", *axes, "total_mass_kg"]
            + [f"{k}.{j}" for j in joints for k in PER_JOINT_DESIGN]
            + [f"{k}.{j}" for k in PER_JOINT_SERVO for j in joints]
            + ["holding_power_W", "gaze_shift_energy_J", "min_clearance_mm", "feasible", "failed"])


TEXT = ("servo", "status", "failed")
"""The text columns: dictionary-encoded (a chunk's distinct values and a code per row; pandas
reads them as categoricals)."""


class Coded:
    """A text column of a chunk: ``codes`` (rows,) into ``values`` (its distinct strings)."""

    def __init__(self, codes: np.ndarray, values: list[str]):
        self.codes = np.asarray(codes, np.int32)
        self.values = list(values)


def schema(axes: tuple[str, ...], joints: tuple[str, ...]):
    import pyarrow as pa

    text = pa.dictionary(pa.int32(), pa.string())
    types = {"point": pa.int64(), "servo": text, "status": text, "feasible": pa.bool_(), "failed": text}
    return pa.schema([(c, types.get(c, pa.float64())) for c in column_names(axes, joints)])


def bytes_per_row(axes: tuple[str, ...], joints: tuple[str, ...], fmt: str, text_bytes: int = 40) -> int:
    """An upper estimate of one row's size on disk, uncompressed: 8 bytes a number (Parquet)
    or 25 characters (CSV: 17 significant digits, sign, exponent, separator), ``text_bytes``
    for the servo, status and failed columns together."""
    n = len(column_names(axes, joints)) - 3
    return n * (8 if fmt == "parquet" else 25) + text_bytes


class TableWriter:
    """Writes a sweep's table chunk by chunk to ``sink`` (a path, or a binary file object)."""

    def __init__(self, sink, fmt: str, axes, joints):
        import pyarrow as pa

        self.schema = schema(tuple(axes), tuple(joints))
        self.fmt = fmt
        self.rows = 0
        if fmt == "parquet":
            import pyarrow.parquet as pq

            self._writer = pq.ParquetWriter(sink, self.schema, compression="zstd")
        else:
            import pyarrow.csv as pcsv

            self._csv_schema = pa.schema([(f.name, pa.uint8() if f.name == "feasible" else pa.string() if f.name in TEXT else f.type)
                                          for f in self.schema])
            self._writer = pcsv.CSVWriter(sink, self._csv_schema, write_options=pcsv.WriteOptions(quoting_style="needed"))

    def write(self, columns: dict) -> None:
        """Append one chunk: ``{column: array, or Coded for a text column}`` of equal lengths,
        every column of the schema."""
        import pyarrow as pa

        def arrow(name, typ):
            c = columns[name]
            if isinstance(c, Coded):
                coded = pa.DictionaryArray.from_arrays(pa.array(c.codes, pa.int32()), pa.array(c.values, pa.string()))
                return coded if self.fmt == "parquet" else coded.cast(pa.string())
            if name == "feasible" and self.fmt == "csv":
                return pa.array(np.asarray(c, np.uint8))
            return pa.array(c, type=typ)

        schema = self.schema if self.fmt == "parquet" else self._csv_schema
        batch = pa.record_batch([arrow(f.name, f.type) for f in schema], schema=schema)
        self._writer.write_batch(batch) if self.fmt == "csv" else self._writer.write_batch(batch, row_group_size=len(batch))
        self.rows += len(batch)

    def close(self) -> None:
        self._writer.close()


def read_table(source, columns=None):
    """The table at ``source`` (a path or Parquet bytes) as a pandas DataFrame, ``columns`` only
    if given. A CSV reads with the same types (``feasible`` as bool)."""
    import pyarrow as pa

    if isinstance(source, (bytes, bytearray)):
        if bytes(source[:4]) == b"PAR1":
            import pyarrow.parquet as pq

            return pq.read_table(pa.BufferReader(source), columns=columns).to_pandas()
        raw = source
        path = None
    else:
        path = Path(source)
    if path is None or path.suffix == ".csv" or _is_csv(path):
        import pyarrow.csv as pcsv

        # Every column by its kind, not by what its values look like (a column of NaN only,
        # a sweep without a gaze shift's energy, is still float; "nan" is a number, not a null).
        if path is None:
            first = bytes(raw).split(b"\n", 1)[0].decode("utf-8")
        else:
            with open(path, encoding="utf-8") as f:
                first = f.readline().rstrip("\n")
        names = [n.strip('"') for n in first.split(",")]
        types = {n: pa.string() if n in TEXT else pa.int64() if n == "point" else pa.uint8() if n == "feasible" else pa.float64()
                 for n in names}
        opts = pcsv.ConvertOptions(include_columns=columns, column_types=types, null_values=[], strings_can_be_null=False)
        t = pcsv.read_csv(pa.BufferReader(bytes(raw)) if path is None else path, convert_options=opts)
        if "feasible" in t.column_names:
            i = t.column_names.index("feasible")
            t = t.set_column(i, "feasible", t.column("feasible").cast(pa.bool_()))
        return t.to_pandas()
    import pyarrow.parquet as pq

    return pq.read_table(path, columns=columns).to_pandas()


def _is_csv(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(4) != b"PAR1"
    except OSError:
        return False

