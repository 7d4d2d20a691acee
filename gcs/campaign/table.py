"""The results table: one row a run, in a Parquet or CSV file (by its suffix), rewritten whole and
atomically (:func:`gcs.atomic.write_atomic`) whenever rows are added, so an interrupted campaign leaves the
table of what finished, never half a file.

Columns are the union of the rows' keys in the order first seen; a column with a float anywhere is floats
throughout (Parquet and CSV columns are one type).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from gcs.atomic import write_atomic
from gcs.campaign.errors import CampaignError, ResultsError

FORMATS = (".parquet", ".csv")


def table_format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise CampaignError(f"{path}: a results table is .parquet or .csv")
    return suffix


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a results table (``run_id`` column required)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    p = Path(path)
    fmt = table_format(p)
    try:
        if fmt == ".parquet":
            table = pq.read_table(p)
        else:  # an empty field is a missing value (no error), as written
            table = pacsv.read_csv(p, convert_options=pacsv.ConvertOptions(strings_can_be_null=True))
    except FileNotFoundError:
        raise CampaignError(f"{p}: no such results table") from None
    except (OSError, pa.ArrowException) as exc:
        raise CampaignError(f"{p}: not a readable results table: {exc}") from None
    if "run_id" not in table.column_names:
        raise CampaignError(f"{p}: not a campaign's results table (no run_id column)")
    rows: list[dict[str, Any]] = table.to_pylist()
    return rows


class ResultTable:
    """The rows so far, and the file they are written to."""

    def __init__(self, path: Path, rows: Iterable[dict[str, Any]] = ()) -> None:
        table_format(path)
        self.path = path
        self.rows: list[dict[str, Any]] = list(rows)
        self.ids = {str(r["run_id"]) for r in self.rows}

    @classmethod
    def open(cls, path: Path) -> ResultTable:
        """The table at ``path``, with its rows if it exists (a resumed campaign)."""
        return cls(path, read_rows(path) if path.exists() else ())

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        self.ids.add(str(row["run_id"]))

    def write(self) -> None:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq

        table = to_arrow(self.rows)
        if self.path.suffix.lower() == ".parquet":
            write_atomic(self.path, lambda tmp: pq.write_table(table, tmp), ResultsError)
        else:
            write_atomic(self.path, lambda tmp: pacsv.write_csv(table, tmp), ResultsError)


def to_arrow(rows: list[dict[str, Any]]) -> Any:
    """The rows as a ``pyarrow.Table`` (module docstring)."""
    import pyarrow as pa

    columns: dict[str, list[Any]] = {}
    for row in rows:
        for key in row:
            columns.setdefault(key, [])
    for key, values in columns.items():
        values.extend(row.get(key) for row in rows)
        if any(isinstance(v, float) for v in values):
            columns[key] = [float(v) if isinstance(v, int | float) else v for v in values]
    return pa.table({k: pa.array(v) for k, v in columns.items()})
