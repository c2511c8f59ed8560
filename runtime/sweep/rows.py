"""A runs.csv row: its columns, its line with row_sha256 over the spec's identity, and
the reverse -- a line verified and parsed back into a typed row."""

from __future__ import annotations

import csv
import hashlib
import io
import re

from qrm_toolchain.runtime.simulation.mission import load as load_mission
from qrm_toolchain.runtime.sweep.spec import Spec

ROW_KEYS = (
    "scenario",
    "run",
    "controller",
    "success",
    "crashed",
    "crash_reason",
    "status",
    "final_ee_error",
    "final_com_error",
    "rms_ee_error",
    "max_tilt_deg",
    "max_pitch_deg",
    "saturation_time",
    "rotor_limit_time",
    "joint_limit_time",
    "vertical_floor_time",
    "peak_rotor_speed",
    "t_end",
)
_BOOL_KEYS, _TEXT_KEYS = ("success", "crashed"), ("scenario", "controller", "crash_reason", "status")
# runs.csv: the row's fields, then row_sha256 = sha256(spec identity + "\n" + the row's
# other fields as written) -- a record checksum as git's objects and SQLite's journal
# pages carry: a row edited by hand, copied from another spec's journal or corrupted
# does not verify, and --resume reruns its run (journal.Journal._load).
DIGEST_KEY = "row_sha256"
CSV_KEYS = (*ROW_KEYS, DIGEST_KEY)
CSV_HEADER = ",".join(CSV_KEYS) + "\n"

_HEX64 = re.compile(r"[0-9a-f]{64}")


def spec_identity(spec: Spec) -> str:
    """What the rows of a sweep depend on besides the run count: the spec (seed,
    scenarios, controllers, integrator, success), the mission file and the model (its
    generated code and its parameter file).  Equal identities: --resume may reuse rows."""
    from qrm_toolchain.runtime.model.shared import shared_model
    from qrm_toolchain.runtime.simulation.mission import mission_path

    mission = load_mission(spec.mission)
    model = shared_model(mission.model)
    h = hashlib.sha256()
    h.update(
        repr(
            (
                spec.name,
                spec.seed,
                spec.controllers,
                spec.scenarios,
                spec.success,
                spec.duration,
                spec.dt,
                spec.method,
                ROW_KEYS,
            )
        ).encode()
    )
    h.update(mission_path(spec.mission).read_bytes())
    h.update(model.digest.encode() + model.model_file.read_bytes())
    return h.hexdigest()


def _row_digest(identity: str, body: str) -> str:
    return hashlib.sha256(f"{identity}\n{body}".encode()).hexdigest()


def _row_body(row: dict) -> str:
    """A row's fields as one CSV line, without its digest or end of line (a text field's
    line breaks become spaces: one row is always one line)."""
    buf = io.StringIO()
    fields = [" ".join(str(row[k]).splitlines()) if k in _TEXT_KEYS else row[k] for k in ROW_KEYS]
    csv.writer(buf, lineterminator="\n").writerow(fields)
    return buf.getvalue()[:-1]


def csv_line(row: dict, identity: str) -> str:
    """One runs.csv line: the fields, the row's digest, "\\n"."""
    body = _row_body(row)
    return f"{body},{_row_digest(identity, body)}\n"


def verify_line(line: str, identity: str) -> tuple[dict | None, str]:
    """(row, '') for a runs.csv line (without its end of line) whose digest verifies and
    whose fields parse, else (None, why) -- never an exception."""
    body, _, digest = line.rpartition(",")
    if not body or not _HEX64.fullmatch(digest):
        return None, f"no {DIGEST_KEY}: not a row this tool wrote"
    if digest != _row_digest(identity, body):
        return None, f"{DIGEST_KEY} does not match: edited, corrupted or another spec's row"
    try:
        (record,) = list(csv.reader([body]))
        if len(record) != len(ROW_KEYS):
            return None, f"{len(record)} fields, expected {len(ROW_KEYS)}"
        return parse_row(dict(zip(ROW_KEYS, record))), ""
    except (ValueError, csv.Error):
        return None, "fields do not parse"


def parse_row(record: dict) -> dict:
    """A runs.csv row with its types (the exact floats: csv writes repr)."""
    row = {}
    for k in ROW_KEYS:
        v = record[k]
        if k in _BOOL_KEYS:
            if v not in ("True", "False"):
                raise ValueError(f"{k} = {v!r}: not True or False")
            row[k] = v == "True"
        elif k in _TEXT_KEYS:
            row[k] = v
        elif k == "run":
            row[k] = int(v)
        else:
            row[k] = float(v)
    return row
