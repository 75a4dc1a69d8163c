"""The robustness study: the verdicts the spec predicts, the report, the command."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import pytest

from stsmc_pin.cli import main
from stsmc_pin.errors import ParameterError
from stsmc_pin.robustness import (
    CHATTER_BOUND,
    CONVERGED_BOUND,
    QUICK_DAMPING,
    QUICK_FRICTION,
    QUICK_INERTIA,
    QUICK_MONTE_CARLO_SAMPLES,
    QUICK_NOISE,
    QUICK_TORQUE,
    robustness_study,
    run_case,
    verdict,
)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """``stsmc-pin robustness --quick``: its output folder and stdout."""
    out = tmp_path_factory.mktemp("robustness")
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["robustness", "--quick", "--out", str(out)]) == 0
    return out, buffer.getvalue()


@pytest.fixture(scope="module")
def cases(quick_run: tuple[Path, str]) -> dict[tuple[str, str, str], dict[str, Any]]:
    record = json.loads((quick_run[0] / "robustness.json").read_text())
    return {(c["fault"], c["level"], c["discretization"]): c for c in record["cases"]}


def _verdicts(cases: dict, fault: str, disc: str) -> dict[str, str]:
    return {lvl: c["verdict"] for (f, lvl, d), c in cases.items() if f == fault and d == disc}


@pytest.mark.slow
def test_quick_study_runs_every_fault_and_discretization(cases: dict) -> None:
    per_disc = len(QUICK_INERTIA) + len(QUICK_NOISE) + len(QUICK_TORQUE) + 3 + 1
    per_disc += len(QUICK_FRICTION) + len(QUICK_DAMPING)
    assert len(cases) == 3 * per_disc
    assert {d for _, _, d in cases} == {"implicit", "implicit-dc", "explicit"}


@pytest.mark.slow
def test_nominal_verdicts_follow_the_spec(cases: dict) -> None:
    # At 1 kHz the implicit schemes converge and the explicit one diverges.
    assert cases[("nominal", "none", "implicit")]["verdict"] == "converged"
    assert cases[("nominal", "none", "implicit-dc")]["verdict"] == "converged"
    assert cases[("nominal", "none", "explicit")]["verdict"] == "diverged"
    # implicit-dc leaves a far smaller error than implicit (spec: 1e-5 vs 2e-8 rad).
    rms = {
        d: max(cases[("nominal", "none", d)]["metrics"]["rms_error"])
        for d in ("implicit", "implicit-dc")
    }
    assert rms["implicit-dc"] < rms["implicit"] / 100


@pytest.mark.slow
@pytest.mark.parametrize("disc", ["implicit", "implicit-dc"])
def test_delay_needs_its_compensation_and_only_then(cases: dict, disc: str) -> None:
    v = _verdicts(cases, "delay", disc)
    assert v["1 sample, no compensation"] == "diverged"
    assert v["1 sample, compensated"] == "converged"
    assert v["none, compensated"] == "diverged"


@pytest.mark.slow
def test_poor_noise_breaks_tracking_and_encoder_noise_makes_the_torque_chatter(
    cases: dict,
) -> None:
    # The deadbeat step passes velocity noise into the torque (about M sigma_v / h):
    # with encoder-like noise the arm still tracks within 0.01 rad, but the torque
    # chatters at several percent of its peak; poor noise loses the tracking.
    for disc in ("implicit", "implicit-dc"):
        v = _verdicts(cases, "noise", disc)
        assert v["1e-6 rad, 1e-3 rad/s"] == "chattering"
        assert v["1e-3 rad, 1e0 rad/s"] == "bounded"
        m = cases[("noise", "1e-6 rad, 1e-3 rad/s", disc)]["metrics"]
        assert max(m["chattering"]) > CHATTER_BOUND * max(m["peak_torque_steady"])
    # Noise erases most of implicit-dc's advantage: its error grows by orders of magnitude.
    clean = max(cases[("nominal", "none", "implicit-dc")]["metrics"]["rms_error"])
    noisy = max(cases[("noise", "1e-6 rad, 1e-3 rad/s", "implicit-dc")]["metrics"]["rms_error"])
    assert noisy > 10 * clean


@pytest.mark.slow
def test_torque_limit_is_respected_and_a_heavier_plant_is_safe(cases: dict) -> None:
    for (fault, _, _), case in cases.items():
        if fault == "torque limit":
            limit = case["settings"]["torque_limit"]
            peaks = case["metrics"]["peak_torque"]
            assert all(p <= lim * (1 + 1e-12) for p, lim in zip(peaks, limit, strict=True))
    for disc in ("implicit", "implicit-dc"):
        assert _verdicts(cases, "inertia", disc)["2x"] == "converged"


@pytest.mark.slow
def test_quick_study_does_not_call_an_unstable_inner_loop_converged(cases: dict) -> None:
    # Plant 0.5x (model/plant inertia 2, the implicit inner loop's stability
    # edge): within 2 s the error still looks settled, but the torque chatters
    # at 1e4-1e5 N m; the full study's 5 s runs see the error grow as well.
    case = cases[("inertia", "0.5x", "implicit")]
    assert case["verdict"] in ("chattering", "bounded")
    assert max(case["metrics"]["chattering"]) > 1e3


def test_verdict_sees_a_chattering_torque_that_tracks() -> None:
    # The same small error with a smooth torque and with a torque chattering at
    # 5 % of its peak: converged, then chattering.
    import numpy as np

    from stsmc_pin.result import Result

    t = np.arange(2001) * 1e-3
    e = 1e-4 * np.sin(np.pi * t)[:, None]
    smooth = 100.0 * np.cos(np.pi * t)[:, None]
    chatter = smooth + 5.0 * (-1.0) ** np.arange(2001)[:, None]
    zeros = np.zeros_like(e)

    def run(tau: np.ndarray) -> Result:
        return Result(t=t, q=e, v=zeros, q_ref=zeros, v_ref=zeros, tau=tau, s=zeros,
                      k1=zeros, k2=zeros, joint_names=["j"], meta={"dt": 1e-3})  # fmt: skip

    assert verdict(run(smooth)) == "converged"
    assert verdict(run(chatter)) == "chattering"


@pytest.mark.slow
def test_unmodeled_friction_and_damping_rows(cases: dict) -> None:
    """Friction and damping the controller does not know act as a disturbance.

    At 20 (N m, N m s/rad) both implicit schemes track within the bound; at
    500 the implicit scheme is left with an error above it while implicit-dc,
    which compensates the measured disturbance, still tracks within it (its
    torque chattering or not: the friction's steep sign change near v = 0 is
    in the torque that cancels it).
    """
    tracks = ("converged", "chattering")  # within CONVERGED_BOUND from 1 s on
    for fault, unit in (("friction", "N m"), ("damping", "N m s/rad")):
        for disc in ("implicit", "implicit-dc"):
            assert _verdicts(cases, fault, disc)[f"20 {unit}"] in tracks
        assert _verdicts(cases, fault, "implicit")[f"500 {unit}"] == "bounded"
        assert _verdicts(cases, fault, "implicit-dc")[f"500 {unit}"] in tracks
        case = cases[(fault, f"20 {unit}", "implicit")]
        assert case["settings"] == {fault: 20.0}
        # The error grows with the unmodeled loss: 500 leaves more than 20 does.
        rms = {
            level: max(cases[(fault, f"{level} {unit}", "implicit")]["metrics"]["rms_error"])
            for level in (20, 500)
        }
        assert rms[500] > 5 * rms[20]


@pytest.mark.slow
def test_report_files_and_stdout(quick_run: tuple[Path, str], cases: dict) -> None:
    out, stdout = quick_run
    md = (out / "robustness.md").read_text()
    assert stdout == md
    titles = ("Where each variant stops converging", "Plant inertia", "computation delay")
    for title in (*titles, "Unmodeled Coulomb friction", "Unmodeled viscous damping"):
        assert title in md
    # One table row per case, and a limit sentence per fault and discretization.
    faults, _, mc = md.partition("## Monte Carlo of combined uncertainties")
    rows = [line for line in faults.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(rows) - faults.count("| level |") == len(cases)
    # The Monte Carlo: one row per case and discretization, from its own sweep folder.
    mc_rows = [line for line in mc.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(mc_rows) == 1 + 2 * 2
    record = json.loads((out / "robustness.json").read_text())
    assert set(record["limits"]) == {
        "inertia", "noise", "torque limit", "friction", "damping", "delay"
    }  # fmt: skip
    assert "does not converge even without a fault" in record["limits"]["noise"]["explicit"]
    assert record["converged_bound_rad"] == CONVERGED_BOUND and record["quick"] is True
    for m in record["monte_carlo"]:
        assert m["n"] == QUICK_MONTE_CARLO_SAMPLES
        low, high = m["ci95"]
        assert low <= m["rate"] <= high
        runs = (out / f"monte-carlo-{m['case']}-quick" / "runs.csv").read_text().splitlines()
        assert len(runs) == 1 + 2 * QUICK_MONTE_CARLO_SAMPLES
        disc = [line for line in runs[1:] if f",{m['discretization']}," in line]
        assert sum(",completed," in line for line in disc) >= m["successes"]
    assert {m["case"] for m in record["monte_carlo"]} == {"paper", "ur5"}


def test_implicit_dc_inertia_boundary() -> None:
    # Spec: implicit-dc's inner loop is stable while the model is below about
    # 4/3 of the plant's inertia, i.e. a plant lighter than about 0.75x diverges.
    assert run_case("implicit-dc", duration=2.0, mass_scale=0.6).status == "diverged"
    result = run_case("implicit-dc", duration=2.0, mass_scale=0.8)
    assert verdict(result) == "converged"


def test_study_refuses_bad_arguments() -> None:
    with pytest.raises(ParameterError, match="^discretizations: 'trapezoid' unknown"):
        robustness_study(discretizations=("trapezoid",))
    with pytest.raises(ParameterError, match="^discretizations: "):
        robustness_study(discretizations=())
    with pytest.raises(ParameterError, match="^duration: "):
        robustness_study(duration=1.0)


def test_ctrl_c_stops_the_whole_study(monkeypatch: pytest.MonkeyPatch) -> None:
    # simulate() turns Ctrl-C into an "interrupted" result; the study must not
    # carry on with the next case as if it were a verdict.
    from stsmc_pin.config import Experiment

    calls = []
    real_run = Experiment.run

    def interrupted_run(self: Experiment, progress: bool | None = None) -> Any:
        short = self.with_changes({"simulation": {**self.config["simulation"], "duration": 0.01}})
        result = real_run(short, progress)
        result.status = "interrupted"
        calls.append(self)
        return result

    monkeypatch.setattr(Experiment, "run", interrupted_run)
    seen: list[Any] = []
    with pytest.raises(KeyboardInterrupt):
        robustness_study(discretizations=("implicit",), on_case=seen.append)
    assert len(calls) == 1 and seen == []


def test_docs_page_reports_every_level_of_the_full_study() -> None:
    # docs/robustness.md pastes a real full run: when the levels change, rerun it.
    from stsmc_pin.robustness import (
        DAMPING_LEVELS,
        DELAY_CASES,
        FRICTION_LEVELS,
        INERTIA_FACTORS,
        NOISE_LEVELS,
        RATE,
        _sci,
    )

    page = (Path(__file__).resolve().parents[1] / "docs" / "robustness.md").read_text()
    rows = [line.split(" | ")[0].lstrip("| ") for line in page.splitlines() if line.count("|") > 10]
    levels = [f"{f:g}x" for f in INERTIA_FACTORS]
    levels += [label for label, _, _ in DELAY_CASES]
    levels += [f"{_sci(s)} rad, {_sci(s * RATE)} rad/s" for s in NOISE_LEVELS]
    levels += [f"{f:g} N m" for f in FRICTION_LEVELS]
    levels += [f"{d:g} N m s/rad" for d in DAMPING_LEVELS]
    for level in levels:
        assert rows.count(level) == 3, level  # one row per discretization
