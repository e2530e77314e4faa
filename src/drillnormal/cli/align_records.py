"""What ``drillnormal align`` prints and logs: one record per round (mm, deg), simulated or
online."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from ._common import default_head_path

if TYPE_CHECKING:
    import pinocchio as pin

    from ..head import SensorHead


def head_flag(path: str | None) -> SensorHead:
    """The head of ``--head`` (default: the bundled nominal paper head)."""
    from ..io.headfile import load_head

    return load_head(default_head_path(path))


def print_rounds(out: dict[str, Any], tol_deg: float, result: Any) -> None:
    """The rounds as a table and the outcome (the true θ only where it is known: simulation)."""
    import math

    truth = any(
        r["theta_true_deg"] is not None and math.isfinite(r["theta_true_deg"]) for r in out["steps"]
    )
    print(f"{'round':>5} {'theta_deg':>10}" + (f" {'true_deg':>10}" if truth else "") + "  status")
    for rec in out["steps"]:
        true = f" {rec['theta_true_deg']:>10.5f}" if truth else ""
        print(f"{rec['round']:>5} {rec['theta_deg']:>10.5f}{true}  {rec['normal_status']}")
    print(f"{result.reason} after {result.rounds} correction(s); tolerance {tol_deg} deg")


def pose_record(T: pin.SE3, prefix: str = "") -> dict[str, Any]:
    """``xyz_mm`` and ``abc_deg`` (KUKA ABC) of a pose."""
    import numpy as np

    from ..spatial import xyzabc_from_pose

    xyz, abc = xyzabc_from_pose(T)
    return {f"{prefix}xyz_mm": xyz * 1e3, f"{prefix}abc_deg": np.rad2deg(abc)}


def alignment_record(args: argparse.Namespace, result: Any) -> dict[str, Any]:
    """The JSON of an alignment run (mm, deg): the outcome and one record per step."""
    import numpy as np

    steps = []
    for k, st in enumerate(result.steps):
        rec = {
            "round": k,
            "theta_deg": np.rad2deg(st.theta),
            "theta_sigma_deg": np.rad2deg(st.theta_sigma),
            "theta_true_deg": np.rad2deg(st.theta_true),
            "h_mm": st.h * 1e3,
            "reading_status": list(st.reading_status),
            "normal_status": str(st.normal_status),
        }
        rec.update(pose_record(st.T_base_tool))
        if st.T_base_target is not None:
            rec.update(pose_record(st.T_base_target, "target_"))
        steps.append(rec)
    return {
        "converged": result.converged,
        "rounds": result.rounds,
        "tol_deg": args.tol_deg,
        "reason": result.reason,
        "theta_deg": np.rad2deg(result.theta),
        "theta_true_deg": np.rad2deg(result.thetas_true[-1]) if result.steps else None,
        "shape": args.shape,
        "robot": args.robot,
        "samples": args.samples,
        "steps": steps,
    }
