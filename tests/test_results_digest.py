"""The results of two fixed-seed ring runs (dil mode, CAMP), reduced to sha256 digests that were
committed before the restructuring of issue 16: a change that is meant to keep behaviour
("same results, bit for bit") must leave them unchanged.

Both runs: the packaged paper study (150 vehicles on ring_2km, the paper's class counts, 3 %
distracted drivers, the default radio), 200 s, dil mode, FCW ``camp``, seed 2:

- ``respond``: the drivers respond to the warnings (the default); ~100 warnings, no crash;
- ``no_response``: ``fcw.driver_response = false``; warnings and crashes (leader hard braking
  and pile-ups, wrecks removed and re-inserted).

What the digests cover, read back from the run directory as a user reads it:

- ``collisions.parquet``, ``vehicles.parquet``, ``warnings.parquet``: every column listed in
  :data:`COVERED`, row order as written, exact values (floats by their bits, ``float.hex``;
  ints and floats of the same value are one value; NaN/None/NA are one value);
- ``summary.json``: every numeric (and boolean) leaf listed in :data:`SUMMARY_LEAVES`, by dotted path
  (``radio.totals.delivered``, ``table_records.0.warnings``; a list of numbers is one leaf).
  Not covered: ``wall_time_s`` and ``real_time_factor`` (wall clock) and the text fields
  (``mode``, ``table``: its numbers are in ``table_records``); ``metadata.json`` (versions,
  paths, wall time) is not read at all.

Robust to column and key order (each part is hashed column by column in name order) and to
the renames of :data:`ALIASES` (``cls`` -> ``class``); a covered column or field that disappears
fails with its name; a new column or field is not part of the digest (it has no "before").

To see the current digests (after a change that is *meant* to change results, and only then):
``.venv/bin/python tests/test_results_digest.py``.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

pytestmark = pytest.mark.sumo

RUNS: dict[str, dict[str, Any]] = {
    "respond": {},
    "no_response": {"fcw.driver_response": False},
}
BASE = {"mode": "dil", "duration": 200.0, "seed": 2, "fcw.algorithm": "camp"}

ALIASES = {"cls": "class"}
"""old column name -> new (issue 16 renames warnings' ``cls`` to ``class``)"""

SUMMARY_EXCLUDED = ("wall_time_s", "real_time_factor", "radio.neighbour_rebuilds")
"""summary leaves (dotted paths) never covered: the wall clock, and a work counter of the radio's neighbour
search (how often its grid was rebuilt: an implementation detail, not a result)"""

TABLES = ("collisions", "vehicles", "warnings")

# fmt: off
COVERED: dict[str, tuple[str, ...]] = {
    "collisions": (
        "at_fault", "at_fault_class", "block_until", "cause", "collider", "collider_class",
        "collider_delta_v", "collider_distracted", "collider_distracted_now",
        "collider_emergency", "collider_gap", "collider_slide", "collider_speed",
        "collider_speed_after", "collider_speed_cosim", "collider_thw", "collider_wrecked",
        "f_aggressive_driving", "f_cut_in", "f_distraction", "f_leader_hard_braking",
        "f_pile_up", "lane", "pile_up", "pos", "time", "type", "victim", "victim_accel",
        "victim_class", "victim_delta_v", "victim_emergency", "victim_lane_change_age",
        "victim_slide", "victim_speed", "victim_speed_after", "victim_wrecked",
    ),
    "vehicles": (
        "alpha", "beta", "class", "crashes", "distance", "driver", "s0", "sumo_id", "tau", "v0",
    ),
    "warnings": (
        "algorithm", "censored", "class", "closed_at", "collided", "host", "host_id", "id",
        "min_ttc_true", "outcome", "positive", "t_min_ttc", "thw_true", "thw_v2v", "time",
        "ttc_true", "ttc_v2v",
    ),
}

SUMMARY_LEAVES: dict[str, str] = {
    "common": """
active_at_end class_counts.aggressive class_counts.conservative class_counts.normal
class_shares.aggressive class_shares.conservative class_shares.normal collisions
collisions_by_class.aggressive collisions_by_class.conservative collisions_by_class.normal
distance_total_km headway_histogram.counts.aggressive headway_histogram.counts.conservative
headway_histogram.counts.normal headway_histogram.hi headway_histogram.lo
headway_histogram.median.aggressive headway_histogram.median.conservative
headway_histogram.median.normal headway_histogram.overflow.aggressive
headway_histogram.overflow.conservative headway_histogram.overflow.normal
headway_histogram.underflow.aggressive headway_histogram.underflow.conservative
headway_histogram.underflow.normal headway_histogram.width insertion_attempts insertion_retries
kinematics.aggressive.p95_abs_accel kinematics.aggressive.p95_abs_jerk
kinematics.aggressive.p999_abs_jerk kinematics.aggressive.p99_abs_jerk
kinematics.aggressive.rms_accel kinematics.aggressive.rms_jerk kinematics.aggressive.samples
kinematics.aggressive.share_jerk_above_2 kinematics.aggressive.share_jerk_above_5
kinematics.all.p95_abs_accel kinematics.all.p95_abs_jerk kinematics.all.p999_abs_jerk
kinematics.all.p99_abs_jerk kinematics.all.rms_accel kinematics.all.rms_jerk
kinematics.all.samples kinematics.all.share_jerk_above_2 kinematics.all.share_jerk_above_5
kinematics.conservative.p95_abs_accel kinematics.conservative.p95_abs_jerk
kinematics.conservative.p999_abs_jerk kinematics.conservative.p99_abs_jerk
kinematics.conservative.rms_accel kinematics.conservative.rms_jerk
kinematics.conservative.samples kinematics.conservative.share_jerk_above_2
kinematics.conservative.share_jerk_above_5 kinematics.normal.p95_abs_accel
kinematics.normal.p95_abs_jerk kinematics.normal.p999_abs_jerk kinematics.normal.p99_abs_jerk
kinematics.normal.rms_accel kinematics.normal.rms_jerk kinematics.normal.samples
kinematics.normal.share_jerk_above_2 kinematics.normal.share_jerk_above_5 mean_speed_at_end
pending_insertion_at_end radio.batches radio.delivery_by_distance.attempted
radio.delivery_by_distance.bin_edges_m radio.delivery_by_distance.delivered
radio.delivery_by_distance.ratio radio.inter_reception_gap.counts
radio.inter_reception_gap.gap_s radio.inter_reception_gap.mean_s_within_hist
radio.inter_reception_gap.overflow radio.inter_reception_gap.overflow_above_s
radio.inter_reception_gap.total radio.sampled_every_batches radio.totals.attempted
radio.totals.broadcasts radio.totals.delivered radio.totals.delivery_ratio
radio.tracking_error.age_bin_edges_s radio.tracking_error.count
radio.tracking_error.position_max_m radio.tracking_error.position_mean_m
radio.tracking_error.position_rms_m radio.tracking_error.speed_max_mps
radio.tracking_error.speed_mean_mps radio.tracking_error.speed_rms_mps reinserted
removed_after_crash simulated_time_s table_records.0.coll_aggressive_driving
table_records.0.coll_cut_in table_records.0.coll_distraction
table_records.0.coll_leader_hard_braking table_records.0.coll_other table_records.0.coll_pile_up
table_records.0.collisions table_records.0.distracted table_records.0.drivers
table_records.0.leader_hard_braking table_records.0.positive table_records.0.ratio
table_records.0.warnings table_records.1.coll_aggressive_driving table_records.1.coll_cut_in
table_records.1.coll_distraction table_records.1.coll_leader_hard_braking
table_records.1.coll_other table_records.1.coll_pile_up table_records.1.collisions
table_records.1.distracted table_records.1.drivers table_records.1.leader_hard_braking
table_records.1.positive table_records.1.ratio table_records.1.warnings
table_records.2.coll_aggressive_driving table_records.2.coll_cut_in
table_records.2.coll_distraction table_records.2.coll_leader_hard_braking
table_records.2.coll_other table_records.2.coll_pile_up table_records.2.collisions
table_records.2.distracted table_records.2.drivers table_records.2.leader_hard_braking
table_records.2.positive table_records.2.ratio table_records.2.warnings
table_records.3.coll_aggressive_driving table_records.3.coll_cut_in
table_records.3.coll_distraction table_records.3.coll_leader_hard_braking
table_records.3.coll_other table_records.3.coll_pile_up table_records.3.collisions
table_records.3.distracted table_records.3.drivers table_records.3.leader_hard_braking
table_records.3.positive table_records.3.ratio table_records.3.warnings
ttc_histogram.counts.aggressive ttc_histogram.counts.conservative ttc_histogram.counts.normal
ttc_histogram.hi ttc_histogram.lo ttc_histogram.median.aggressive
ttc_histogram.median.conservative ttc_histogram.median.normal ttc_histogram.overflow.aggressive
ttc_histogram.overflow.conservative ttc_histogram.overflow.normal
ttc_histogram.underflow.aggressive ttc_histogram.underflow.conservative
ttc_histogram.underflow.normal ttc_histogram.width vehicles waiting_for_reinsertion warnings
warnings_positive wrecks_at_end
""",
    "respond": "",
    "no_response": """
collisions_by_cause.leader-hard-braking collisions_by_cause.pile-up
""",
}
"""summary.json leaves covered: those of both runs, and each run's own (``collisions_by_cause``
has a key per cause that occurred)"""

DIGESTS: dict[str, dict[str, str]] = {
    "respond": {
        "collisions": "bef6cf2d3f7a3b01b3fb285f09b7cbd657cd5ddd3bc64431f11d28b379e3d087",
        "vehicles": "6114c8b54053fcd1964f582717e01d6c4b39aca3fd63e41e9bb30dfdb2c249c6",
        "warnings": "8ca5c4abe3dfaaf09528f17fba62a9e6bfff8116d0dd2cb887613652634f0ec9",
        "summary": "1cba46751e7f6104c936595758ad239bb4e4f412dea02374a94adf322c921bbf",
    },
    "no_response": {
        "collisions": "336842f93952e6732c6a272787c6ae3b57461db4e741c357c0e471599719502f",
        "vehicles": "7ac0840ae3fa0ce782e46e8679a9ab8b8d5ec511512727643b84f603cafcb5ad",
        "warnings": "9721691e139e604090a5dc94e0a8c9390dc3dc2eec455b82aa29f2ceae89cd17",
        "summary": "b26f997cf93a7d69a617f742107e4cf6395212873855e1ccaec0d7f5aa2506fb",
    },
}
# fmt: on


# ------------------------------------------------------------------ canonical values
def canon(v: Any) -> str:
    """One value as text: exact for numbers (float.hex of the float value: 3 and 3.0 are one
    value, -0.0 is not 0.0), NaN/None/NA as ``NA``, booleans as T/F, anything else by str."""
    if v is None or v is pd.NA or v is pd.NaT:
        return "NA"
    if isinstance(v, bool | np.bool_):
        return "T" if v else "F"
    if isinstance(v, int | np.integer | float | np.floating):
        f = float(v)
        return "NA" if math.isnan(f) else f.hex()
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ",".join(canon(x) for x in v) + "]"
    return "s:" + str(v)


def table_columns(df: pd.DataFrame) -> dict[str, str]:
    """column name (aliases applied) -> its values as one canonical string (row order kept)."""
    out = {}
    for col in df.columns:
        name = ALIASES.get(str(col), str(col))
        if name in out:
            raise AssertionError(f"column {name!r} twice (after renaming {ALIASES})")
        out[name] = "\x1f".join(canon(x) for x in df[col].astype(object).tolist())
    return out


def summary_leaves(summary: dict[str, Any]) -> dict[str, str]:
    """dotted path -> canonical value of every numeric or boolean leaf of summary.json (a list
    of numbers is one leaf; a list of tables is indexed); text and the wall clock left out."""
    out: dict[str, str] = {}

    def walk(prefix: str, v: Any) -> None:
        if isinstance(v, dict):
            for k, x in v.items():
                walk(f"{prefix}.{k}" if prefix else str(k), x)
        elif isinstance(v, list) and any(isinstance(x, dict | list) for x in v):
            for i, x in enumerate(v):
                walk(f"{prefix}.{i}", x)
        elif isinstance(v, list):
            if not any(isinstance(x, str) for x in v):
                out[prefix] = canon(v)
        elif v is None or isinstance(v, bool | int | float):
            out[prefix] = canon(v)

    for key, value in summary.items():
        walk(key, value)
    return {k: v for k, v in out.items() if k not in SUMMARY_EXCLUDED}


def digest(parts: dict[str, str], covered) -> str:
    h = hashlib.sha256()
    for name in sorted(covered):
        h.update(name.encode())
        h.update(b"\x1e")
        h.update(parts[name].encode())
        h.update(b"\x1d")
    return h.hexdigest()


# ------------------------------------------------------------------ the runs
def run_outputs(name: str, out: Path) -> dict[str, Any]:
    from cosim.engine import run
    from cosim.scenario import load_scenario

    sc = load_scenario(None, {**BASE, **RUNS[name]})
    run(sc, out_dir=out, progress=False)
    got: dict[str, Any] = {t: pd.read_parquet(out / f"{t}.parquet") for t in TABLES}
    got["summary"] = json.loads((out / "summary.json").read_text())
    return got


def summary_covered(name: str) -> list[str]:
    return [*SUMMARY_LEAVES["common"].split(), *SUMMARY_LEAVES[name].split()]


def digests_of(name: str, got: dict[str, Any]) -> tuple[dict[str, str], dict[str, list[str]]]:
    """(part -> digest over its covered keys, part -> covered keys that are missing)."""
    digests, missing = {}, {}
    for part in (*TABLES, "summary"):
        if part == "summary":
            parts = summary_leaves(got["summary"])
            covered = summary_covered(name)
        else:
            parts = table_columns(got[part])
            covered = COVERED[part]
        digests[part] = digest(parts, [c for c in covered if c in parts])
        missing[part] = [c for c in covered if c not in parts]
    return digests, missing


@pytest.mark.parametrize("name", list(RUNS))
def test_ring_results_unchanged(name, tmp_path):
    got = run_outputs(name, tmp_path / name)
    digests, missing = digests_of(name, got)
    for part, keys in missing.items():
        assert not keys, f"{name}: {part} lost covered fields {keys}"
    if name == "no_response":  # the run this digest stands for: crashes, pile-ups, re-insertion
        assert len(got["collisions"]) > 0 and got["collisions"]["pile_up"].astype(bool).any()
        assert got["summary"]["reinserted"] > 0
    assert len(got["warnings"]) > 0
    changed = {p: d for p, d in digests.items() if d != DIGESTS[name].get(p)}
    assert not changed, (
        f"{name}: the results differ from the committed digest in {sorted(changed)} "
        f"(collisions {len(got['collisions'])}, warnings {len(got['warnings'])}); now {changed}")


def test_canon_is_exact_and_order_free():
    """The digest's own rules: exact floats, column order free, renames aliased."""
    a = pd.DataFrame({"x": [1.0, 0.1], "cls": ["a", "b"]})
    b = pd.DataFrame({"class": ["a", "b"], "x": [1, 0.1]})  # order, alias, 1 == 1.0
    c = pd.DataFrame({"x": [1.0, math.nextafter(0.1, 1.0)], "cls": ["a", "b"]})  # one ulp off
    da, db, dc = (digest(table_columns(d), ["class", "x"]) for d in (a, b, c))
    assert da == db
    assert da != dc
    assert canon(float("nan")) == canon(None) == canon(pd.NA)
    assert canon(-0.0) != canon(0.0)
    s = summary_leaves({"wall_time_s": 1.0, "mode": "dil", "r": {"a": [1, 2], "b": 0.5},
                        "t": [{"n": 3}]})
    assert s == {"r.a": "[0x1.0000000000000p+0,0x1.0000000000000p+1]", "r.b": "0x1.0000000000000p-1",
                 "t.0.n": "0x1.8000000000000p+1"}


if __name__ == "__main__":  # print the current digests (to update DIGESTS deliberately)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        for name in RUNS:
            got = run_outputs(name, Path(d) / name)
            digests, missing = digests_of(name, got)
            print(f'    "{name}": {json.dumps(digests, indent=8)},')
            print(f"  # {name} summary leaves: {' '.join(sorted(summary_leaves(got['summary'])))}")
            print(f"  # {name}: collisions {len(got['collisions'])}, warnings "
                  f"{len(got['warnings'])}, missing {missing}", file=sys.stderr)
