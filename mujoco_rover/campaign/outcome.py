"""How one scored run came out for one method: alarm, diagnosis, detected, correct, early, ...

The run-level classification that ``metrics`` counts and ``report`` draws (definitions in
``docs/detectors.md``, "Metrics"). ``row`` is a ledger row (``location``, ``magnitude``,
``onset_s``, ...), ``d`` one method's detector dict (``row["score"]["diagnoses"][method]``).
This module imports nothing of the campaign package, so that ``metrics`` and ``report`` both
import it without importing each other.
"""

from __future__ import annotations

from typing import Mapping


def alarm_s(d: Mapping) -> float | None:
    """The method's first alarm, s (None without one)."""
    a = d.get("alarm") or {}
    return a.get("first_s") if a.get("raised") and a.get("first_s") is not None else None


def n_alarms(d: Mapping) -> int:
    """The run's alarms: the length of an ``alarms`` list if the detector gives one, else 1
    if it raised its alarm."""
    if isinstance(d.get("alarms"), list):
        return len(d["alarms"])
    return 1 if (d.get("alarm") or {}).get("raised") else 0


def locations(d: Mapping) -> list[str]:
    """The diagnosed locations, in the diagnosis's order."""
    return [f["location"] for f in d.get("diagnosis") or []]


def decided_s(d: Mapping) -> float | None:
    """When the method's first finding was decided, s: its ``decided_s`` (the last tick its
    verdict read), or its ``detected_s`` for a detector that gives no ``decided_s``; None
    without a finding."""
    found = d.get("diagnosis") or []
    if not found:
        return None
    f = found[0]
    v = f.get("decided_s")
    return v if v is not None else f.get("detected_s")


def isolation_delay_s(row: Mapping, d: Mapping) -> float | None:
    """The first finding's :func:`decided_s` minus the injected onset, s (None for a fault-free
    run or without a finding)."""
    v = decided_s(d)
    if row.get("location") is None or v is None or row.get("onset_s") is None:
        return None
    return float(v) - float(row["onset_s"])


def outcome(d: Mapping) -> str:
    """The confusion matrix's column: the diagnosed locations joined by ``;``, ``"not
    isolated"`` for an alarm without a finding, ``"none"`` without an alarm."""
    locs = locations(d)
    if locs:
        return ";".join(locs)
    return "not isolated" if (d.get("alarm") or {}).get("raised") else "none"


def correct(row: Mapping, d: Mapping) -> bool:
    """Isolated exactly as injected: one finding, at the injected location."""
    return locations(d) == [row["location"]]


def detected(row: Mapping, d: Mapping) -> bool:
    """An alarm at or after the injected onset."""
    a = alarm_s(d)
    return a is not None and a >= row["onset_s"]


def early(row: Mapping, d: Mapping) -> bool:
    """An alarm before the injected onset."""
    a = alarm_s(d)
    return a is not None and a < row["onset_s"]


def missed(d: Mapping) -> bool:
    """No alarm at all (a faulty run)."""
    return alarm_s(d) is None


def wrong(row: Mapping, d: Mapping) -> bool:
    """Some diagnosed location that was not injected."""
    return any(loc != row["location"] for loc in locations(d))


def false_alarm(row: Mapping, d: Mapping) -> bool:
    """An alarm in a fault-free run."""
    return row.get("location") is None and alarm_s(d) is not None


def scored(row: Mapping) -> bool:
    """A finished run with a score (failed runs count in ``runs`` only)."""
    return row.get("status") == "done" and bool(row.get("score"))


def diagnosis(row: Mapping, method: str) -> Mapping | None:
    """The method's detector dict of a scored run (None if the run is not scored by it)."""
    if not scored(row):
        return None
    return row["score"].get("diagnoses", {}).get(method)


# ----------------------------------------------------------------------------- mission outcome

def fdir(row: Mapping) -> bool:
    """Whether the run had the onboard response on (the ``fdir`` axis; false for every row
    until the response exists, and for the rows of a ledger from before it)."""
    return bool(row.get("fdir", False))


def twin_key(row: Mapping) -> tuple:
    """What a faulty run shares with its fault-free twin: the scenario, noise, seed, duration,
    condition set, rover and ``fdir`` (everything but the fault)."""
    return (row.get("scenario"), row.get("noise"), row.get("seed"), row.get("duration_s"),
            row.get("conditions"), row.get("rover") or "jackal", fdir(row))


def missions(rows) -> dict[int, dict | None]:
    """Per run, its mission outcome with ``recovered_s`` resolved (None for a run without one:
    failed, or from a ledger older than the mission record).

    A faulty run's reference is the ``cross_track_p95_m`` of the finished fault-free run of the
    same :func:`twin_key` (the spec's first fault-free run of a cell has the cell's seed); without
    one in the ledger ``recovered_s`` and ``recovery_reference_m`` are null."""
    from ..mission import recovered_from_profile
    rows = list(rows)
    reference: dict[tuple, float] = {}
    for r in rows:
        m = (r.get("score") or {}).get("mission") if r.get("status") == "done" else None
        if m is not None and r.get("location") is None and m.get("cross_track_p95_m") is not None:
            reference.setdefault(twin_key(r), m["cross_track_p95_m"])
    out: dict[int, dict | None] = {}
    for r in rows:
        m = (r.get("score") or {}).get("mission") if r.get("status") == "done" else None
        if m is None:
            out[r["run"]] = None
            continue
        d = {k: v for k, v in m.items() if k != "recovery"}
        ref = reference.get(twin_key(r)) if r.get("location") is not None else None
        d["recovered_s"] = recovered_from_profile(m.get("recovery"), ref)
        d["recovery_reference_m"] = ref
        out[r["run"]] = d
    return out
