"""Compare two records of `fepg.train` runs (``capture_before.py`` / ``capture_after.py``).

    python compare.py BEFORE.npz AFTER.npz [--tolerance 1e-12]

For every case and field (keys ``<case>/<field>``, e.g. ``via_cmaes/history/rollouts``) it
prints ``bit-identical`` (same shape and the same float64 bytes), or the maximum relative
difference max |a − b| / max(|a|, tiny) (a from BEFORE; NaN against NaN counts as equal,
NaN or inf against anything else as an infinite difference), or a shape mismatch; then the
keys present in only one file. Exit status 1 if any field differs by more than the
tolerance (1e-12 relative), has another shape, or is missing from AFTER; keys only in
AFTER are listed but do not fail. ``_meta`` (JSON: versions, settings, wall times) is
shown, never compared.

The new API may name a field differently: :data:`FIELD_MAP` maps a name of BEFORE to its
name in AFTER, either a field for every case (``"history/step_size": "history/alpha"``)
or one case's whole key (``"jump/history/outcome": "jump/history/result"``), which wins
over a field's mapping.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

RECEDING_CASES = (
    "online_arm_pgsd",
    "online_arm_model_gradient",
    "online_arm_model_gradient_a400",
    "online_car_pgsd",
)
"""The RecedingHorizon cases: θ, costs and tracking per step before."""
ONGOING_CASES = ("reinforce_arm_resets", "reinforce_online_arm")
"""Reinforce(resets=True) and OnlineReinforce: costs and tracking per step before."""
STEP_CURVES = {"costs": "history/step_costs", "tracking": "history/step_tracking"}

FIELD_MAP: dict[str, str] = {
    # train's history column of the noiseless cost of the mean: optimize's name (train is
    # optimize(GradientDescent(...)) now). Only the train_* cases had "noiseless_cost"
    # (optimize's cases had "cost" before too). "history/metric", no longer recorded by
    # train, is computed by capture_after.py and stored under its old name.
    "history/noiseless_cost": "history/cost",
    # the LearningResult is per update in every loop now: the learners along one
    # trajectory keep their per-step curves in the history (RecedingHorizon its θ per
    # step too); the new per-update costs, tracking and (RecedingHorizon) thetas are keys
    # only in AFTER, checked against these curves by capture_after.py
    **{
        f"{case}/{old}": f"{case}/{new}"
        for case in RECEDING_CASES
        for old, new in {**STEP_CURVES, "thetas": "history/step_thetas"}.items()
    },
    **{
        f"{case}/{old}": f"{case}/{new}"
        for case in ONGOING_CASES
        for old, new in STEP_CURVES.items()
    },
}
"""BEFORE name -> AFTER name (the redesign's renames)."""

TOLERANCE = 1e-12
TINY = np.finfo(float).tiny
META = "_meta"


def split(key: str) -> tuple[str, str]:
    """``"case/history/x"`` -> ``("case", "history/x")``."""
    case, _, field = key.partition("/")
    return case, field


def after_key(key: str) -> str:
    """The name under which AFTER should hold BEFORE's ``key`` (:data:`FIELD_MAP`): the
    mapping of the whole key if it has one, else that of its field, else the key."""
    if key in FIELD_MAP:
        return FIELD_MAP[key]
    case, field = split(key)
    return f"{case}/{FIELD_MAP[field]}" if field in FIELD_MAP else key


def difference(a: np.ndarray, b: np.ndarray) -> tuple[str, float]:
    """A verdict and the max relative difference of two arrays (inf on shape mismatch)."""
    if a.shape != b.shape:
        return f"shape {a.shape} -> {b.shape}", np.inf
    a64, b64 = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if (
        a.dtype == b.dtype
        and np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes()
    ):
        return "bit-identical", 0.0
    if a64.size == 0:
        return "bit-identical (empty)", 0.0
    both_nan = np.isnan(a64) & np.isnan(b64)
    same = (a64 == b64) | both_nan
    if same.all():
        return "equal values, other bits (±0, NaN payload or dtype)", 0.0
    with np.errstate(invalid="ignore", over="ignore"):
        rel = np.abs(a64 - b64) / np.maximum(np.abs(a64), TINY)
    rel = np.where(same, 0.0, rel)
    rel = np.where(np.isnan(rel), np.inf, rel)  # NaN or inf against anything else
    worst = float(rel.max())
    at = np.unravel_index(int(np.argmax(rel)), rel.shape)
    where = f" at {tuple(int(i) for i in at)}" if a64.ndim else ""
    return (
        f"max rel diff {worst:.3e}{where} ({float(a64[at])!r} -> {float(b64[at])!r}), "
        f"{int((~same).sum())}/{a64.size} entries differ"
    ), worst


def meta(data: np.lib.npyio.NpzFile) -> dict:
    return json.loads(str(data[META][()])) if META in data.files else {}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    parser.add_argument(
        "--tolerance",
        type=float,
        default=TOLERANCE,
        help=f"max relative difference allowed (default {TOLERANCE:g})",
    )
    args = parser.parse_args(argv)
    with np.load(args.before) as before, np.load(args.after) as after:
        for label, data in (("before", before), ("after", after)):
            m = meta(data)
            if m:
                print(
                    f"{label}: fepg {m.get('fepg_file')} (commit {m.get('fepg_commit')}), "
                    f"numpy {m.get('numpy')}, python {m.get('python')}, "
                    f"{m.get('seconds', {}).get('total', float('nan')):.1f} s"
                )
        b_keys = [k for k in before.files if k != META]
        a_keys = {k for k in after.files if k != META}
        cases = {split(k)[0] for k in b_keys}
        failed, matched, worst = [], set(), 0.0
        n_identical = 0
        current = None
        for key in b_keys:
            case, field = split(key)
            if case != current:
                print(f"\n{case}")
                current = case
            other = after_key(key)
            shown = field if other == key else f"{field} (-> {other})"
            if other not in a_keys:
                print(f"  {shown:40s} MISSING in after")
                failed.append(key)
                continue
            matched.add(other)
            verdict, rel = difference(before[key], after[other])
            n_identical += verdict == "bit-identical"
            worst = max(worst, rel)
            flag = "" if rel <= args.tolerance else "   FAIL"
            if flag:
                failed.append(key)
            print(f"  {shown:40s} {verdict}{flag}")
        only_after = sorted(a_keys - matched)
        only_before = [k for k in b_keys if after_key(k) not in a_keys]
        print(f"\nkeys only in before ({len(only_before)}): {only_before or 'none'}")
        print(f"keys only in after ({len(only_after)}): {only_after or 'none'}")
        print(
            f"\n{len(b_keys)} fields of {len(cases)} cases: {n_identical} bit-identical, "
            f"max rel diff {worst:.3e}, {len(failed)} over {args.tolerance:g} or missing"
        )
        if failed:
            print("FAILED: " + ", ".join(failed))
            return 1
        print("OK")
        return 0


if __name__ == "__main__":
    sys.exit(main())
