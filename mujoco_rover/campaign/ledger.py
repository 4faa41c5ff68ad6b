"""The campaign ledger: ``DIR/campaign.sqlite``, which loses nothing (docs/campaigns.md).

Stdlib ``sqlite3`` in WAL mode with ``synchronous=FULL``; the driver is its only writer and
commits one transaction per finished run. A run's row is inserted only if absent (the primary
key is the run's index in the spec order), so a ``kill -9`` of the driver or of a worker at any
moment loses at most the runs in flight and duplicates none; running the campaign again runs
exactly the runs that have no row.

Schema (``LEDGER_SCHEMA``)::

    meta(key TEXT PRIMARY KEY, value TEXT)    schema, name, spec_hash, spec (canonical JSON),
                                              spec_text (the TOML as read), source,
                                              mujoco_version, detectors (JSON list), created,
                                              wall_s (driver wall time, summed over invocations)
    runs(run INTEGER PRIMARY KEY,             index in spec order
         scenario, noise, seed, location, magnitude, onset_s, duration_s,   the parameters
         status TEXT ('done' | 'failed'), error TEXT, wall_s REAL,
         score TEXT (JSON: what campaign.score.score returned; NULL when failed),
         finished TEXT (UTC ISO time))
"""

from __future__ import annotations

import json
import sqlite3
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

from .spec import Campaign, Run

LEDGER_SCHEMA = "mujoco-rover.campaign-ledger/1"
LEDGER_NAME = "campaign.sqlite"

_CREATE = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    run INTEGER PRIMARY KEY,
    scenario TEXT NOT NULL,
    noise TEXT NOT NULL,
    seed INTEGER NOT NULL,
    location TEXT,
    magnitude REAL,
    onset_s REAL,
    duration_s REAL NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('done', 'failed')),
    error TEXT,
    wall_s REAL NOT NULL,
    score TEXT,
    finished TEXT NOT NULL,
    rover TEXT
);
"""

_COLUMNS = ("run", "scenario", "noise", "seed", "location", "magnitude", "onset_s",
            "duration_s", "status", "error", "wall_s", "score", "rover")


class LedgerError(ValueError):
    """A ledger that cannot be used for this campaign (one line for the user)."""


def _connect(path: Path) -> sqlite3.Connection:
    con = sqlite3.connect(str(path), timeout=30.0, isolation_level=None)  # explicit BEGIN
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=FULL")
    return con


class Ledger:
    """An open ledger (use as a context manager, or call :meth:`close`).

    Parameters
    ----------
    path : Path
        The ``campaign.sqlite`` file.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self._con = _connect(self.path)

    # -- opening ------------------------------------------------------------------------
    @classmethod
    def open_for(cls, folder: Path, campaign: Campaign, *, mujoco_version: str,
                 detectors: list[str]) -> "Ledger":
        """Create ``folder/campaign.sqlite`` for ``campaign``, or open it to resume.

        Raises
        ------
        LedgerError
            When the folder's ledger holds another spec, another MuJoCo version or other
            detectors.
        """
        path = Path(folder) / LEDGER_NAME
        fresh = not path.exists()
        try:
            led = cls(path)
        except sqlite3.DatabaseError as e:
            raise LedgerError(f"{str(path)!r} is not a campaign ledger ({e})") from None
        try:
            if fresh or not led._has_meta():
                led._init(campaign, mujoco_version, detectors)
            else:
                led.check(campaign, mujoco_version=mujoco_version, detectors=detectors)
        except sqlite3.DatabaseError as e:
            led.close()
            raise LedgerError(f"{str(path)!r} is not a campaign ledger ({e})") from None
        except BaseException:
            led.close()
            raise
        return led

    @classmethod
    def open_existing(cls, folder: Path) -> "Ledger":
        """Open a campaign folder's ledger to read it (``campaign-report``)."""
        path = Path(folder) / LEDGER_NAME
        if not path.is_file():
            raise LedgerError(f"{str(folder)!r} holds no {LEDGER_NAME}: not a campaign folder")
        try:
            led = cls(path)
            if not led._has_meta():
                led.close()
                raise LedgerError(f"{str(path)!r} holds no campaign")
        except sqlite3.DatabaseError as e:
            raise LedgerError(f"{str(path)!r} is not a campaign ledger ({e})") from None
        return led

    def _has_meta(self) -> bool:
        try:
            return self._con.execute("SELECT value FROM meta WHERE key='spec_hash'").fetchone() is not None
        except sqlite3.OperationalError:   # no table yet
            return False

    def _init(self, campaign: Campaign, mujoco_version: str, detectors: list[str]) -> None:
        meta = {
            "schema": LEDGER_SCHEMA,
            "name": campaign.name,
            "spec_hash": campaign.hash,
            "spec": json.dumps(campaign.canonical(), sort_keys=True, allow_nan=False),
            "spec_text": campaign.text,
            "source": campaign.source,
            "mujoco_version": mujoco_version,
            "detectors": json.dumps(detectors),
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        con = self._con
        con.execute("BEGIN IMMEDIATE")
        try:
            for stmt in _CREATE.strip().split(";"):
                if stmt.strip():
                    con.execute(stmt)
            con.executemany("INSERT OR IGNORE INTO meta (key, value) VALUES (?, ?)", meta.items())
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            raise

    def meta(self) -> dict[str, str]:
        return dict(self._con.execute("SELECT key, value FROM meta"))

    def check(self, campaign: Campaign, *, mujoco_version: str, detectors: list[str]) -> None:
        """Refuse to resume a ledger of another campaign (one-line :class:`LedgerError`)."""
        m = self.meta()
        if m.get("spec_hash") != campaign.hash:
            raise LedgerError(
                f"{str(self.path.parent)!r} holds campaign {m.get('name')!r} with another spec "
                f"(hash {m.get('spec_hash', '?')[:12]}, this one {campaign.hash[:12]}); give a "
                "new --out folder, or the spec it was started with")
        if m.get("mujoco_version") != mujoco_version:
            raise LedgerError(
                f"{str(self.path.parent)!r} was started on MuJoCo {m.get('mujoco_version')}, "
                f"this is {mujoco_version}: its runs would not match; give a new --out folder")
        if json.loads(m.get("detectors", "[]")) != detectors:
            raise LedgerError(
                f"{str(self.path.parent)!r} was scored with the detectors "
                f"{', '.join(json.loads(m.get('detectors', '[]')))}, not "
                f"{', '.join(detectors)}: give the same --detector flags, or a new --out folder")

    def check_training(self, info: dict) -> None:
        """Record the training set of the data-driven detectors (meta ``training``: its
        campaign, spec hash and runs) in a new ledger, or refuse to resume one trained on
        another set (one-line :class:`LedgerError`)."""
        text = json.dumps(info, sort_keys=True)
        had = self.meta().get("training")
        if had is None:
            con = self._con
            con.execute("BEGIN IMMEDIATE")
            try:
                con.execute("INSERT OR IGNORE INTO meta (key, value) VALUES ('training', ?)",
                            (text,))
                con.execute("COMMIT")
            except BaseException:
                con.execute("ROLLBACK")
                raise
        elif json.loads(had) != json.loads(text):
            raise LedgerError(f"{str(self.path.parent)!r} was scored with data-driven detectors "
                              f"trained on campaign {json.loads(had).get('campaign')!r} "
                              f"(hash {json.loads(had).get('spec_hash', '?')[:12]}), not on "
                              f"{info.get('campaign')!r}: give the same --train, or a new --out folder")

    # -- writing ------------------------------------------------------------------------
    def record(self, run: Run, *, status: str, error: str | None, wall_s: float,
               score: dict | None) -> bool:
        """Write one finished run in its own transaction; False if it was already there."""
        if status not in ("done", "failed"):
            raise ValueError(f"status must be 'done' or 'failed', got {status!r}")
        p = run.params()
        self._rover_column(add=True)
        row = (p["run"], p["scenario"], p["noise"], p["seed"], p["location"], p["magnitude"],
               p["onset_s"], p["duration_s"], status, error, float(wall_s),
               None if score is None else json.dumps(score, allow_nan=False, sort_keys=True),
               datetime.now(timezone.utc).isoformat(timespec="seconds"), p["rover"])
        con = self._con
        con.execute("BEGIN IMMEDIATE")
        try:
            cur = con.execute("INSERT OR IGNORE INTO runs (run, scenario, noise, seed, location, "
                              "magnitude, onset_s, duration_s, status, error, wall_s, score, "
                              "finished, rover) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?)", row)
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            raise
        return cur.rowcount == 1

    def forget_failed(self) -> int:
        """Delete the failed runs' rows in one transaction (``--retry-failed``), so that the
        campaign runs them again; return how many. A crash after it loses nothing: a run
        without a row is run by the next invocation anyway."""
        con = self._con
        con.execute("BEGIN IMMEDIATE")
        try:
            cur = con.execute("DELETE FROM runs WHERE status = 'failed'")
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            raise
        return cur.rowcount

    def add_wall(self, seconds: float) -> None:
        """Add one invocation's driver wall time to the campaign's (meta ``wall_s``)."""
        con = self._con
        con.execute("BEGIN IMMEDIATE")
        try:
            row = con.execute("SELECT value FROM meta WHERE key='wall_s'").fetchone()
            total = (float(row[0]) if row else 0.0) + float(seconds)
            con.execute("INSERT OR REPLACE INTO meta (key, value) VALUES ('wall_s', ?)",
                        (repr(total),))
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            raise

    # -- reading ------------------------------------------------------------------------
    def finished(self) -> set[int]:
        """Indices of the runs with a row (done or failed)."""
        return {r for (r,) in self._con.execute("SELECT run FROM runs")}

    def counts(self) -> dict[str, int]:
        c = dict(self._con.execute("SELECT status, COUNT(*) FROM runs GROUP BY status"))
        return {"done": c.get("done", 0), "failed": c.get("failed", 0)}

    def total_runs(self) -> int:
        """The number of runs the ledger's spec expands to."""
        return len(json.loads(self.meta()["spec"])["runs"])

    def spec(self) -> dict:
        """The canonical expanded spec the ledger was started with."""
        return json.loads(self.meta()["spec"])

    def _rover_column(self, add: bool = False) -> bool:
        """Whether the runs table has the ``rover`` column (ledgers from before issue 29 have
        not: their runs are the Jackal's); ``add`` adds it."""
        cols = {r[1] for r in self._con.execute("PRAGMA table_info(runs)")}
        if "rover" not in cols and add:
            self._con.execute("ALTER TABLE runs ADD COLUMN rover TEXT")
            return True
        return "rover" in cols

    def rows(self) -> Iterator[dict]:
        """The finished runs as the contract's dicts, in spec order, one at a time; each with
        its ``fdir`` (the spec's ``fdir`` axis: the canonical spec's ``run_fdir`` by run index,
        false for a spec without FDIR runs), which the runs table does not repeat."""
        columns = _COLUMNS if self._rover_column() else _COLUMNS[:-1]
        run_fdir = self.spec().get("run_fdir") or []
        cur = self._con.execute(f"SELECT {', '.join(columns)} FROM runs ORDER BY run")
        for values in cur:
            d = dict(zip(columns, values))
            d["rover"] = d.get("rover") or "jackal"
            d["fdir"] = bool(run_fdir[d["run"]]) if d["run"] < len(run_fdir) else False
            d["score"] = None if d["score"] is None else json.loads(d["score"])
            yield d

    def close(self) -> None:
        self._con.close()

    def __enter__(self) -> "Ledger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
