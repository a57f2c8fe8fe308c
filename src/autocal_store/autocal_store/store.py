"""The calibration store: a database of every unit's calibrations, verifications and noise results.

SQLite by default (a file), PostgreSQL for a `postgresql://` URL (psycopg 3). Every write is
one transaction: a record and its triads land together or not at all. SQLite runs in WAL mode
with a busy time-out and takes the write lock at the start of a transaction (BEGIN IMMEDIATE),
so two rigs writing at once wait for each other instead of failing or losing a row.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import os
import pathlib
from typing import Optional

import sqlalchemy as sa
from sqlalchemy import event

from . import schema

ENV = "AUTOCAL_STORE"
DEFAULT_NAME = "autocal-store.sqlite"
KINDS = ("calibration", "verification", "noise")
BUSY_TIMEOUT_MS = 60_000


class StoreError(RuntimeError):
    """A store that cannot be opened or a record it refuses; one line naming the store and the entry."""


@dataclasses.dataclass
class TriadRecord:
    """One triad of a record: its correction, parameters with sigmas, residuals and status."""

    name: str
    kind: str
    units: str
    matrix: Optional[list] = None
    parameters: dict = dataclasses.field(default_factory=dict)
    residuals: dict = dataclasses.field(default_factory=dict)
    status: str = "ok"


@dataclasses.dataclass
class Record:
    """One stored result of a unit (a calibration, a verification or a noise characterisation)."""

    unit: str
    kind: str
    run: str
    time: str
    status: str
    rig: str = ""
    procedure_name: str = ""
    procedure_sha256: str = ""
    software: str = ""
    temperature: Optional[float] = None
    run_directory: str = ""
    document: dict = dataclasses.field(default_factory=dict)
    triads: list = dataclasses.field(default_factory=list)
    verifies: Optional[str] = None      # a verification: the run id of the calibration it checked
    id: Optional[int] = None
    stored: str = ""


def utc_time(value) -> str:
    """A time as the store keeps it: UTC, ISO 8601 with microseconds, so text order is time order."""
    if isinstance(value, str):
        try:
            value = datetime.datetime.fromisoformat(value.strip().replace("Z", "+00:00"))
        except ValueError:
            raise StoreError(f"time {value!r}: not an ISO 8601 date or time (e.g. 2026-12-16 or "
                             f"2026-12-16T12:00:00Z)") from None
    if not isinstance(value, datetime.datetime):
        raise StoreError(f"time {value!r}: not a date and time")
    if value.tzinfo is None:
        value = value.replace(tzinfo=datetime.timezone.utc)
    return value.astimezone(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def now() -> str:
    return utc_time(datetime.datetime.now(datetime.timezone.utc))


def plain(value):
    """JSON-safe plain values: numpy to Python, NaN and infinities to None (PostgreSQL's JSON has none)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return plain(value.tolist())
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    return number if math.isfinite(number) else None


def location(store=None, output_root=None) -> str:
    """Where the store is: --store, else $AUTOCAL_STORE, else autocal-store.sqlite beside the output root."""
    chosen = store or os.environ.get(ENV)
    if chosen:
        return str(chosen)
    root = pathlib.Path(output_root or "runs").resolve()
    return str(root.parent / DEFAULT_NAME)


def _url(where: str) -> sa.URL:
    if where.startswith(("postgresql://", "postgres://", "postgresql+psycopg://")):
        url = sa.make_url(where)
        return url.set(drivername="postgresql+psycopg")
    if "://" in where and not where.startswith("sqlite://"):
        raise StoreError(f"store {where}: unknown kind of URL (allowed: a file path, sqlite:///FILE, "
                         f"postgresql://...)")
    if where.startswith("sqlite://"):
        return sa.make_url(where)
    path = pathlib.Path(where).expanduser()
    if path.is_dir():
        raise StoreError(f"store {where}: is a directory (name a file, e.g. {path / DEFAULT_NAME})")
    path.parent.mkdir(parents=True, exist_ok=True)
    return sa.URL.create("sqlite", database=str(path.resolve()))


def _sqlite_setup(engine):
    @event.listens_for(engine, "connect")
    def _connect(dbapi_connection, _record):
        # Our own BEGIN (below) instead of the driver's implicit one.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA journal_mode = WAL")
        cursor.execute("PRAGMA synchronous = FULL")
        cursor.execute("PRAGMA foreign_keys = ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _begin(connection):
        # The write lock at the start: two writers queue instead of failing at their first write.
        connection.exec_driver_sql("BEGIN IMMEDIATE")


class Store:
    """An open store; `Store(location)` creates or migrates the tables on first use."""

    def __init__(self, where: str):
        self.where = str(where)
        url = _url(self.where)
        self.backend = url.get_backend_name()
        try:
            if self.backend == "sqlite":
                self.engine = sa.create_engine(url, poolclass=sa.pool.NullPool)
                _sqlite_setup(self.engine)
            else:
                self.engine = sa.create_engine(url, poolclass=sa.pool.NullPool)
            self._migrate()
        except sa.exc.SQLAlchemyError as exc:
            raise StoreError(f"store {self.display}: cannot open ({_reason(exc)})") from None

    @property
    def display(self):
        """The location without a password."""
        if "://" not in self.where:
            return self.where
        return sa.make_url(self.where).render_as_string(hide_password=True)

    def close(self):
        self.engine.dispose()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- schema -----------------------------------------------------------------------------

    def _migrate(self):
        with self.engine.begin() as conn:
            if self.backend == "postgresql":
                # One migrating process at a time across the lab's rigs.
                conn.execute(sa.text("SELECT pg_advisory_xact_lock(7426001)"))
            version = self._version(conn)
            if version > schema.VERSION:
                raise StoreError(f"store {self.display}: schema version {version} is newer than this "
                                 f"autocal's ({schema.VERSION}): update autocal")
            for target in range(version + 1, schema.VERSION + 1):
                schema.MIGRATIONS[target - 1](conn)
                conn.execute(schema.schema_version.delete())
                conn.execute(schema.schema_version.insert().values(version=target, applied=now()))

    def _version(self, conn):
        if not sa.inspect(conn).has_table("schema_version"):
            return 0
        value = conn.execute(sa.select(sa.func.max(schema.schema_version.c.version))).scalar()
        return int(value or 0)

    def version(self):
        with self.engine.connect() as conn:
            return self._version(conn)

    # --- writing ----------------------------------------------------------------------------

    def add(self, record: Record) -> tuple:
        """Stores a record and its triads in one transaction; returns (id, added).

        The same run stored again with the same content is a no-op (added False); with other
        content it is refused."""
        _check(record)
        try:
            with self.engine.begin() as conn:
                return self._insert(conn, record)
        except sa.exc.SQLAlchemyError as exc:
            raise StoreError(f"store {self.display}: cannot store {record.kind} {record.run} of unit "
                             f"{record.unit} ({_reason(exc)})") from None

    def _insert(self, conn, record):
        unit_id = self._unit_id(conn, record.unit)
        rec = schema.records.c
        existing = conn.execute(sa.select(rec.id, rec.document).where(
            rec.unit_id == unit_id, rec.kind == record.kind, rec.run == record.run)).first()
        document = plain(record.document)
        if existing is not None:
            if existing.document == document:
                return existing.id, False
            raise StoreError(f"store {self.display}: unit {record.unit} already has a {record.kind} of run "
                             f"{record.run} with other content")
        verifies = None
        if record.verifies:
            verifies = conn.execute(sa.select(rec.id).where(
                rec.unit_id == unit_id, rec.kind == "calibration", rec.run == record.verifies)).scalar()
        record_id = conn.execute(schema.records.insert().values(
            unit_id=unit_id, kind=record.kind, run=record.run, time=utc_time(record.time), rig=record.rig or "",
            procedure_name=record.procedure_name or "", procedure_sha256=record.procedure_sha256 or "",
            software=record.software or "", temperature=plain(record.temperature), status=record.status,
            run_directory=str(record.run_directory or ""), verifies=verifies, document=document,
            stored=now())).inserted_primary_key[0]
        if record.triads:
            conn.execute(schema.triads.insert(), [
                {"record_id": record_id, "name": t.name, "kind": t.kind, "units": t.units,
                 "matrix": plain(t.matrix), "parameters": plain(t.parameters), "residuals": plain(t.residuals),
                 "status": t.status} for t in record.triads])
        return record_id, True

    def _unit_id(self, conn, name):
        # The dialects' insert here, not at import: the postgresql dialect alone takes a second to import.
        if self.backend == "postgresql":
            from sqlalchemy.dialects.postgresql import insert
        else:
            from sqlalchemy.dialects.sqlite import insert
        conn.execute(insert(schema.units).values(name=name, created=now())
                     .on_conflict_do_nothing(index_elements=["name"]))
        return conn.execute(sa.select(schema.units.c.id).where(schema.units.c.name == name)).scalar_one()

    def add_noise(self, unit, run, time, triads, rig="", run_directory="", software="", temperature=None,
                  document=None, status="ok"):
        """Stores a noise characterisation: `triads` = {name: {kind, units, ...figures}}; returns (id, added).

        The figures of each triad (e.g. noise density, bias instability, random walk per axis)
        go into the triad's `parameters` as given."""
        rows = [TriadRecord(name, str(v.get("kind", "")), str(v.get("units", "")), None,
                            {k: x for k, x in v.items() if k not in ("kind", "units")}, {}, status)
                for name, v in triads.items()]
        return self.add(Record(unit=unit, kind="noise", run=run, time=time, status=status, rig=rig,
                               software=software, temperature=temperature, run_directory=str(run_directory),
                               document=document or {"triads": triads}, triads=rows))

    # --- reading ----------------------------------------------------------------------------

    def units(self) -> list:
        """[(name, last calibration Record or None, last verification Record or None)], by name."""
        with self.engine.connect() as conn:
            names = conn.execute(sa.select(schema.units.c.name).order_by(schema.units.c.name)).scalars().all()
        return [(name, self.latest(name, "calibration", with_document=False),
                 self.latest(name, "verification", with_document=False)) for name in names]

    def records(self, unit, kind="calibration", until=None, with_document=True) -> list:
        """A unit's records of one kind, oldest first (up to `until`, a time, when given)."""
        rec = schema.records.c
        columns = [c for c in schema.records.c if with_document or c.name != "document"]
        query = (sa.select(*columns, schema.units.c.name.label("unit_name"))
                 .join(schema.units, schema.units.c.id == rec.unit_id)
                 .where(schema.units.c.name == unit, rec.kind == kind).order_by(rec.time, rec.id))
        if until is not None:
            query = query.where(rec.time <= utc_time(until))
        with self.engine.connect() as conn:
            rows = conn.execute(query).all()
            ids = [row.id for row in rows]
            triads = {}
            if ids:
                for t in conn.execute(sa.select(schema.triads).where(schema.triads.c.record_id.in_(ids))
                                      .order_by(schema.triads.c.id)):
                    triads.setdefault(t.record_id, []).append(
                        TriadRecord(t.name, t.kind, t.units, t.matrix, t.parameters or {}, t.residuals or {}, t.status))
            verified = {}
            wanted = {row.verifies for row in rows if row.verifies}
            if wanted:
                verified = dict(conn.execute(sa.select(rec.id, rec.run).where(rec.id.in_(wanted))).all())
        return [Record(unit=row.unit_name, kind=row.kind, run=row.run, time=row.time, status=row.status,
                       rig=row.rig, procedure_name=row.procedure_name, procedure_sha256=row.procedure_sha256,
                       software=row.software, temperature=row.temperature, run_directory=row.run_directory,
                       document=row.document if with_document else {}, triads=triads.get(row.id, []),
                       verifies=verified.get(row.verifies), id=row.id, stored=row.stored) for row in rows]

    def latest(self, unit, kind="calibration", until=None, with_document=True) -> Optional[Record]:
        found = self.records(unit, kind, until, with_document=False)
        return self._with_document(found[-1]) if found and with_document else (found[-1] if found else None)

    def _with_document(self, record):
        """The record with its document, read for it alone (a unit's list is read without them)."""
        with self.engine.connect() as conn:
            record.document = conn.execute(sa.select(schema.records.c.document)
                                           .where(schema.records.c.id == record.id)).scalar_one()
        return record

    def calibration_at(self, unit, when=None) -> Record:
        """The calibration in force at a time: the last one of the unit made by then that succeeded."""
        if not self.has_unit(unit):
            raise StoreError(f"store {self.display}: no unit {unit!r} (units: "
                             f"{', '.join(n for n, _, _ in self.units()) or 'none'})")
        usable = [r for r in self.records(unit, "calibration", when, with_document=False) if r.status != "failed"]
        if not usable:
            at = f" by {when}" if when else ""
            raise StoreError(f"store {self.display}: unit {unit!r} has no calibration{at}")
        return self._with_document(usable[-1])

    def has_unit(self, unit):
        with self.engine.connect() as conn:
            return conn.execute(sa.select(schema.units.c.id).where(schema.units.c.name == unit)).first() is not None

    def count(self, unit, kind="calibration"):
        rec = schema.records.c
        with self.engine.connect() as conn:
            return conn.execute(sa.select(sa.func.count()).select_from(schema.records)
                                .join(schema.units, schema.units.c.id == rec.unit_id)
                                .where(schema.units.c.name == unit, rec.kind == kind)).scalar_one()


def _check(record):
    if record.kind not in KINDS:
        raise StoreError(f"record kind {record.kind!r}: allowed {', '.join(KINDS)}")
    if not isinstance(record.unit, str) or not record.unit.strip() or not record.unit.isprintable():
        raise StoreError(f"unit {record.unit!r}: a unit name is a non-empty printable string")
    if not isinstance(record.run, str) or not record.run.strip() or not record.run.isprintable():
        raise StoreError(f"run {record.run!r}: a run id is a non-empty printable string")
    utc_time(record.time)


def _reason(exc):
    """The driver's first line, without SQLAlchemy's background link."""
    text = str(getattr(exc, "orig", None) or exc)
    return text.strip().splitlines()[0] if text.strip() else type(exc).__name__
