"""The store's tables (SQLAlchemy Core, the same on SQLite and PostgreSQL) and their migrations.

Schema version 1 (docs/store.md describes every column):

- `schema_version` (one row): the version the tables are at.
- `units`: one row per unit (`name`, its serial or the name given with `--unit`).
- `records`: one row per stored result of a unit: `kind` calibration | verification | noise,
  `run` (the run id, unique per unit and kind), `time` (UTC, ISO 8601), `rig`, procedure
  name and sha256, software version, `temperature` (degC, mean of the run's observations),
  `status`, `run_directory`, `verifies` (a verification: the calibration record it checked),
  `document` (the whole result as JSON: the calibration file's content, the verification's
  residuals, the noise figures).
- `triads`: one row per triad of a record: `matrix`, `parameters` (bias, scale,
  misalignment and their sigmas), `residuals` (rms and max), `status`, as JSON.

A migration is a function from version N - 1 to N, run in the transaction that records N.
"""

import sqlalchemy as sa

VERSION = 1

metadata = sa.MetaData()

schema_version = sa.Table(
    "schema_version", metadata,
    sa.Column("version", sa.Integer, nullable=False),
    sa.Column("applied", sa.String(40), nullable=False),
)

units = sa.Table(
    "units", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("name", sa.String(200), nullable=False, unique=True),
    sa.Column("created", sa.String(40), nullable=False),
)

records = sa.Table(
    "records", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("unit_id", sa.Integer, sa.ForeignKey("units.id"), nullable=False),
    sa.Column("kind", sa.String(20), nullable=False),
    sa.Column("run", sa.String(200), nullable=False),
    sa.Column("time", sa.String(40), nullable=False),
    sa.Column("rig", sa.String(200), nullable=False),
    sa.Column("procedure_name", sa.String(200), nullable=False),
    sa.Column("procedure_sha256", sa.String(64), nullable=False),
    sa.Column("software", sa.String(200), nullable=False),
    sa.Column("temperature", sa.Float, nullable=True),
    sa.Column("status", sa.String(40), nullable=False),
    sa.Column("run_directory", sa.Text, nullable=False),
    sa.Column("verifies", sa.Integer, sa.ForeignKey("records.id"), nullable=True),
    sa.Column("document", sa.JSON, nullable=False),
    sa.Column("stored", sa.String(40), nullable=False),
    sa.UniqueConstraint("unit_id", "kind", "run", name="one_record_per_run"),
    sa.Index("records_by_unit_time", "unit_id", "kind", "time"),
)

triads = sa.Table(
    "triads", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("record_id", sa.Integer, sa.ForeignKey("records.id", ondelete="CASCADE"), nullable=False),
    sa.Column("name", sa.String(100), nullable=False),
    sa.Column("kind", sa.String(20), nullable=False),
    sa.Column("units", sa.String(20), nullable=False),
    sa.Column("matrix", sa.JSON, nullable=True),
    sa.Column("parameters", sa.JSON, nullable=False),
    sa.Column("residuals", sa.JSON, nullable=False),
    sa.Column("status", sa.String(200), nullable=False),
    sa.UniqueConstraint("record_id", "name", name="one_row_per_triad"),
)


def _to_1(connection):
    """The first schema: every table above."""
    metadata.create_all(connection)


# MIGRATIONS[n - 1] takes the tables from version n - 1 to n.
MIGRATIONS = [_to_1]
assert len(MIGRATIONS) == VERSION
