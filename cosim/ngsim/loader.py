"""Load NGSIM trajectories into one SI frame: standard NGSIM columns and the shipped pair formats.

Three input formats (column names are matched case-insensitively):

``ngsim``
    The standard NGSIM trajectory columns (``Vehicle_ID, Frame_ID, Local_Y, v_Vel, v_Acc,
    Preceding`` required; ``Lane_ID``, ``v_Length``, ``Space_Headway`` used when present), US
    customary units by default. The leader's position in the same frame comes from the leader's
    own row (``Preceding`` joined on ``Frame_ID``); where the leader has no row in the file and a
    ``Space_Headway`` column exists (standard NGSIM: front-to-front, 0 = no leader), the leader's
    position is ``Local_Y + Space_Headway``. The Coifman & Li file is of this format.
``pairs``
    The leader-follower pair file of TeRyZh (``period, follower_id, leader_id, t, x_follower,
    x_leader, v_follower, a_follower, leader_length``; ft by default). ``x_*`` are front bumpers.
``emd``
    The EMD-denoised pair file of durraniu (``vehicle_id, frame_id, local_y, v_vel, v_acc,
    preceding, preceding_local_y, preceding_length``; metres by default).

Every format becomes the same long frame, one row per (driver, frame), SI units:

=============  ==========================================================================
``driver``     int, dense driver code (labels in ``frame.attrs["driver_labels"]``)
``leader``     int, leader vehicle id in the source file (0 = none)
``frame``      int, 0.1 s frame number
``y``          m, own longitudinal position (the file's reference point)
``v``          m/s, own speed
``a``          m/s^2, own acceleration (as recorded, smoothed later)
``y_leader``   m, leader position in the same reference, NaN when unknown
``len_leader`` m, leader length, NaN when unknown
``lane``       float, lane number, NaN when the file has none
=============  ==========================================================================

Choices made here (README "Modelling choices"):

- A *driver* is a follower vehicle: the NGSIM vehicle id (``ngsim``, ``emd``), or the pair
  ``(period, follower_id)`` for the multi-period pair file; a vehicle in several pairs is one
  driver. Duplicate (driver, frame) rows keep the first occurrence.
- Units: ``units=None`` means the format's native unit (ft for ``ngsim`` and ``pairs``, m for
  ``emd``); ``"ft"`` converts with 1 ft = 0.3048 m (exact, international foot).
- The Coifman & Li ``Local_Y`` is about one vehicle length behind the front bumper for *both*
  vehicles, so leader-minus-own position is a same-reference (rear-to-rear) spacing that equals
  the front-to-front spacing up to the difference in the two vehicles' lengths.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

FT = 0.3048
"""m per international foot (exact)."""

FRAME_S = 0.1
"""s per NGSIM frame (10 Hz, NGSIM documentation)."""

Format = Literal["auto", "ngsim", "pairs", "emd"]
FORMATS = ("ngsim", "pairs", "emd")
NATIVE_UNITS = {"ngsim": "ft", "pairs": "ft", "emd": "m"}

REQUIRED = {
    "ngsim": ("vehicle_id", "frame_id", "local_y", "v_vel", "v_acc", "preceding"),
    "pairs": (
        "period", "follower_id", "leader_id", "t", "x_follower", "x_leader", "v_follower",
        "a_follower", "leader_length",
    ),
    "emd": (
        "vehicle_id", "frame_id", "local_y", "v_vel", "v_acc", "preceding", "preceding_local_y",
        "preceding_length",
    ),
}
OPTIONAL = {
    "ngsim": ("lane_id", "v_length", "space_headway"),
    "pairs": (),
    "emd": ("lane_id",),
}


class NgsimError(ValueError):
    """An NGSIM input cannot be used: missing file, missing columns, unknown format or units.

    Attributes
    ----------
    path : str
        The offending file.
    missing : tuple of str
        Missing column names (empty when the problem is something else).
    """

    def __init__(self, path: str | Path, message: str, missing: Sequence[str] = ()):
        self.path = str(path)
        self.missing = tuple(missing)
        super().__init__(f"{self.path}: {message}")


def _read_header(path: Path) -> list[str]:
    if not path.is_file():
        raise NgsimError(path, "no such file")
    try:
        return list(pd.read_csv(path, nrows=0).columns)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as err:
        raise NgsimError(path, f"cannot be read as CSV ({err})") from None


def detect_format(columns: Sequence[str]) -> str | None:
    """The format whose required columns are all present (case-insensitive), or None.

    Pair formats are tried first because the EMD file also carries NGSIM-style columns.
    """
    lower = {c.strip().lower() for c in columns}
    for fmt in ("pairs", "emd", "ngsim"):
        if set(REQUIRED[fmt]) <= lower:
            return fmt
    return None


def load(path: str | Path, fmt: Format = "auto", units: Literal["ft", "m"] | None = None) -> pd.DataFrame:
    """Load one trajectory file (CSV, optionally compressed) into the SI long frame.

    Parameters
    ----------
    path : str or Path
        CSV or CSV.gz file.
    fmt : {"auto", "ngsim", "pairs", "emd"}
        Input format; ``"auto"`` detects it from the column names.
    units : {"ft", "m"} or None
        Length unit of the file (speeds per s, accelerations per s^2); None = the format's native
        unit (``NATIVE_UNITS``).

    Returns
    -------
    pandas.DataFrame
        Columns ``driver, leader, frame, y, v, a, y_leader, len_leader, lane`` (see the module
        docstring), sorted by driver then frame. ``attrs`` holds ``format``, ``units``, ``path``,
        ``driver_labels`` (list of str, index = driver code).

    Raises
    ------
    NgsimError
        Missing file, unreadable CSV, unknown format or units, missing columns (all named).
    """
    path = Path(path)
    header = _read_header(path)
    if fmt not in ("auto", *FORMATS):
        raise NgsimError(path, f"unknown format {fmt!r}; known formats: auto, {', '.join(FORMATS)}")
    if units not in (None, "ft", "m"):
        raise NgsimError(path, f"unknown units {units!r}; allowed: ft, m")
    by_lower = {c.strip().lower(): c for c in header}
    if fmt == "auto":
        detected = detect_format(header)
        if detected is None:
            # report against the format that is closest (fewest missing columns)
            best = min(FORMATS, key=lambda f: len(set(REQUIRED[f]) - set(by_lower)))
            missing = [c for c in REQUIRED[best] if c not in by_lower]
            raise NgsimError(
                path,
                f"format not recognised; closest is {best!r}, which is missing columns: "
                + ", ".join(missing),
                missing,
            )
        fmt = detected
    missing = [c for c in REQUIRED[fmt] if c not in by_lower]
    if missing:
        raise NgsimError(path, f"missing columns for format {fmt!r}: " + ", ".join(missing), missing)
    wanted = [c for c in (*REQUIRED[fmt], *OPTIONAL[fmt]) if c in by_lower]
    raw = pd.read_csv(path, usecols=[by_lower[c] for c in wanted])
    raw.columns = [c.strip().lower() for c in raw.columns]
    unit = units or NATIVE_UNITS[fmt]
    k = FT if unit == "ft" else 1.0
    if fmt == "ngsim":
        out, labels = _from_ngsim(raw, k)
    elif fmt == "pairs":
        out, labels = _from_pairs(raw, k)
    else:
        out, labels = _from_emd(raw, k)
    out = out.drop_duplicates(["driver", "frame"], keep="first")
    out = out.sort_values(["driver", "frame"], kind="stable").reset_index(drop=True)
    if out.empty:
        raise NgsimError(path, "contains no trajectory rows")
    out.attrs.update(format=fmt, units=unit, path=str(path), driver_labels=labels)
    return out


def _codes(keys: pd.Series) -> tuple[np.ndarray, list[str]]:
    codes, uniques = pd.factorize(keys, sort=True)
    return codes.astype(np.int64), [str(u) for u in uniques]


def _lane(raw: pd.DataFrame) -> np.ndarray:
    if "lane_id" in raw:
        return raw["lane_id"].to_numpy(float)
    return np.full(len(raw), np.nan)


def _from_ngsim(raw: pd.DataFrame, k: float) -> tuple[pd.DataFrame, list[str]]:
    veh = raw["vehicle_id"].to_numpy(np.int64)
    frame = raw["frame_id"].to_numpy(np.int64)
    lead = raw["preceding"].fillna(0).to_numpy(np.int64)
    y = raw["local_y"].to_numpy(float) * k
    length = raw["v_length"].to_numpy(float) * k if "v_length" in raw else np.full(len(raw), np.nan)
    own = pd.DataFrame({"vehicle": veh, "frame": frame, "y": y, "length": length})
    own = own.drop_duplicates(["vehicle", "frame"], keep="first")  # a 1:1 join keeps row order
    key = pd.DataFrame({"vehicle": lead, "frame": frame})
    joined = key.merge(own, on=["vehicle", "frame"], how="left")  # keeps left order
    y_leader = joined["y"].to_numpy(float, copy=True)
    len_leader = joined["length"].to_numpy(float)
    y_leader[lead == 0] = np.nan
    if "space_headway" in raw:
        sh = raw["space_headway"].to_numpy(float) * k
        fill = np.isnan(y_leader) & (lead != 0) & (sh > 0)
        y_leader[fill] = y[fill] + sh[fill]
    driver, labels = _codes(pd.Series(veh))
    out = pd.DataFrame(
        {
            "driver": driver,
            "leader": lead,
            "frame": frame,
            "y": y,
            "v": raw["v_vel"].to_numpy(float) * k,
            "a": raw["v_acc"].to_numpy(float) * k,
            "y_leader": y_leader,
            "len_leader": len_leader,
            "lane": _lane(raw),
        }
    )
    return out, labels


def _from_pairs(raw: pd.DataFrame, k: float) -> tuple[pd.DataFrame, list[str]]:
    key = raw["period"].astype(str) + ":" + raw["follower_id"].astype(str)
    driver, labels = _codes(key)
    out = pd.DataFrame(
        {
            "driver": driver,
            "leader": raw["leader_id"].to_numpy(np.int64),
            "frame": np.rint(raw["t"].to_numpy(float) / FRAME_S).astype(np.int64),
            "y": raw["x_follower"].to_numpy(float) * k,
            "v": raw["v_follower"].to_numpy(float) * k,
            "a": raw["a_follower"].to_numpy(float) * k,
            "y_leader": raw["x_leader"].to_numpy(float) * k,
            "len_leader": raw["leader_length"].to_numpy(float) * k,
            "lane": np.full(len(raw), np.nan),
        }
    )
    return out, labels


def _from_emd(raw: pd.DataFrame, k: float) -> tuple[pd.DataFrame, list[str]]:
    driver, labels = _codes(raw["vehicle_id"])
    out = pd.DataFrame(
        {
            "driver": driver,
            "leader": raw["preceding"].fillna(0).to_numpy(np.int64),
            "frame": raw["frame_id"].to_numpy(np.int64),
            "y": raw["local_y"].to_numpy(float) * k,
            "v": raw["v_vel"].to_numpy(float) * k,
            "a": raw["v_acc"].to_numpy(float) * k,
            "y_leader": raw["preceding_local_y"].to_numpy(float) * k,
            "len_leader": raw["preceding_length"].to_numpy(float) * k,
            "lane": _lane(raw),
        }
    )
    return out, labels
