"""Print how far the package's limited closed loops are from the independent simulation.

The cases of tests/test_limits_independent.py, run once each: the maximum
differences over the run on ``q`` [rad] and ``s``, the relative ones on
``k1``, ``k2``, and the limited samples. docs/developers/testing.md quotes
the output.

    python tools/oracle_agreement.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import independent as ind  # noqa: E402
import test_limits_independent as cases  # noqa: E402

from stsmc_pin.result import Result  # noqa: E402


def show(label: str, run: Result, ref: dict[str, np.ndarray]) -> None:
    n = run.t.size
    dq, ds = (float(np.max(np.abs(getattr(run, k) - ref[k][:n]))) for k in ("q", "s"))
    dk = max(
        float(np.max(np.abs(getattr(run, k) - ref[k][:n]) / np.abs(ref[k][:n])))
        for k in ("k1", "k2")
    )
    print(
        f"{label}: {run.status}, q {dq:.1e} rad, s {ds:.1e}, k1/k2 {dk:.1e} relative, "
        f"limited {int(ref['limited'][:n].sum())}, infeasible {int(ref['infeasible'][:n].sum())}"
    )


def main() -> None:
    limit, weak, fx = cases.PAPER_LIMIT, cases.WEAK_LIMIT, cases.EFFECTS
    for disc, duration in (("implicit", 2.0), ("implicit-dc", 2.0), ("explicit", 0.5)):
        law = ind.paper_law(tau_max=limit, discretization=disc)
        run = cases._limited_paper_run(limit, duration, disc)
        show(f"{limit.tolist()} {disc} {duration} s", run, ind.paper_closed_loop(law, duration))
    run = cases._limited_paper_run(weak, 0.6)
    show(f"{weak.tolist()} 0.6 s", run, ind.paper_closed_loop(ind.paper_law(tau_max=weak), 0.6))
    plant = {
        "damping": list(fx.damping),
        "friction": list(fx.friction),
        "armature": list(fx.armature),
        "friction_velocity": fx.v_s,
    }
    law = ind.paper_law(tau_max=limit)
    run = cases._limited_paper_run(limit, 2.0, plant=plant)
    show("joint effects, rk4, 2 s", run, ind.paper_closed_loop(law, 2.0, effects=fx))
    sine = {"kind": "sine", "amplitude": 3.0, "frequency": 2.0}
    ref = ind.paper_closed_loop(
        law, 1.0, effects=fx, disturbance=ind.sine_disturbance(3.0, 2.0), integrator="dop853"
    )
    for tol in (None, 1e-11):
        run = cases._limited_paper_run(
            limit, 1.0, plant=plant, disturbance=sine, fixed_step=False, plant_tolerance=tol
        )
        show(f"joint effects, adaptive ({tol or 'default'}) vs DOP853, 1 s", run, ref)


if __name__ == "__main__":
    main()
