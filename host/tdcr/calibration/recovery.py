"""How close a calibration came to a known truth (the sim's [plant]): every identifiable quantity, fitted against true, with its 1-sigma from the fit's covariance.

A robot turned about its base z axis, with the tracker's frame turned back, predicts the same
tips: the data fixes the tendon angles and the frame's rotation only up to that common turn
(the fit's priors pick one, and its per-parameter sigma of an angle is mostly that choice). So
the comparison first turns the fitted robot by the gauge angle, the mean over all tendons of
fitted minus true angle, and then compares what does not depend on it: each tendon's angle,
the frame rotation (the turn from the true to the turned fitted frame, about the tracker's
axes), lengths, radii, stretch, stiffness, offsets, the frame translation and the marker. Sigmas are
the fit's covariance carried through these same functions (a numerical Jacobian), so the turn
itself is accounted for.

Judging a recovery (verdict): the quantities are correlated (the frame's turn about x and its
shift along y move the tip alike, so one chance error shows in both), and a fit whose covariance
is right still puts one of 15 quantities beyond 2 sigma often and beyond 3 sigma in a few
percent of runs. "Every quantity within k sigma" is therefore a test that fails a correct fit by
chance, more often the more quantities there are. The verdict instead asks two questions whose
chance of failing a correct fit is known: is the whole error vector, weighed by its covariance
(its squared Mahalanobis distance, chi-square with as many degrees of freedom as independent
quantities), within what a correct fit exceeds with probability `chance`; and is no single
quantity farther off than the two-sided Gaussian bound at chance / (2 x count) (Bonferroni), the
check for one parameter badly off among many good ones.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tdcr.calibration.fit import FitResult
from tdcr.calibration.model import rotation_matrix, rotation_vector
from tdcr.robot import Robot


@dataclasses.dataclass
class Quantity:
    """One identifiable quantity: its fitted and true value and the fit's 1-sigma, in `unit`."""

    name: str
    unit: str
    fitted: float
    true: float
    sigma: float

    @property
    def z(self) -> float:
        """(fitted - true) in sigmas."""
        return (self.fitted - self.true) / self.sigma if self.sigma > 0 else math.inf


_SCALE = {"mm": 1e3, "deg": 180.0 / math.pi, "": 1.0}


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _angles(robot: Robot) -> np.ndarray:
    return np.array([a for seg in robot.segments for a in seg.tendon_angles])


def _values(robot: Robot, truth: Robot, spec_terms: tuple[str, ...]) -> list[tuple[str, str, float]]:
    """(name, unit, value in SI) of every compared quantity of robot, in gauge-free form."""
    cal = robot.calibration
    gauge = float(np.mean(_wrap(_angles(robot) - _angles(truth))))
    out: list[tuple[str, str, float]] = []
    # Turning the robot by -gauge about its base z puts its angles in the truth's gauge; the
    # frame then carries Rz(gauge) for the same tips.
    turned = rotation_matrix(cal.frame_rotation) @ rotation_matrix([0.0, 0.0, gauge])
    # About the tracker's axes: about the base's, the error would turn with the gauge.
    error = rotation_vector(turned @ rotation_matrix(truth.calibration.frame_rotation).T)
    out += [(f"frame rotation error {a}", "deg", float(error[i])) for i, a in enumerate("xyz")]
    out += [(f"frame translation {a}", "mm", float(cal.frame_translation[i])) for i, a in enumerate("xyz")]
    first = 0
    for k, seg in enumerate(robot.segments):
        out.append((f"segment {k} length", "mm", seg.length))
        out.append((f"segment {k} tendon radius", "mm", seg.tendon_radius))
        true_seg = truth.segments[k]
        for t, (angle, true_angle) in enumerate(zip(seg.tendon_angles, true_seg.tendon_angles)):
            # Near the true angle, as a number comparable with it.
            value = true_angle + float(_wrap(np.array(angle - gauge - true_angle)))
            out.append((f"tendon {first + t} angle", "deg", value))
        first += seg.tendon_count
        if "stretch" in spec_terms:
            out.append((f"segment {k} cable stretch", "", cal.tendon_stretch[k]))
        if "stiffness" in spec_terms and k > 0:
            out.append((f"segment {k} bending stiffness", "", cal.bending_stiffness[k]))
    out += [(f"tendon {i} offset", "mm", v) for i, v in enumerate(cal.tendon_offsets)]
    if "marker" in spec_terms:
        out += [(f"tip marker {a}", "mm", float(cal.tip_marker[i])) for i, a in enumerate("xyz")]
    return out


def _propagate(result: FitResult, truth: Robot) -> tuple[list, list, np.ndarray]:
    """(fitted, true) lists of (name, unit, SI value) and the quantities' covariance, the fit's
    carried through _values by a numerical Jacobian."""
    if result.covariance is None:
        raise ValueError("the fit has no covariance")
    if len(truth.segments) != len(result.robot.segments):
        raise ValueError("the truth is another chain")
    terms = result.spec.terms
    fitted = _values(result.robot, truth, terms)
    true = _values(truth, truth, terms)
    base = np.array([v for _, _, v in fitted])
    jacobian = np.zeros((len(base), len(result.x)))
    for j, p in enumerate(result.model.parameters):
        h = 1e-6 * p.prior
        moved = result.x.copy()
        moved[j] += h
        jacobian[:, j] = (np.array([v for _, _, v in _values(result.model.robot(moved), truth, terms)]) - base) / h
    return fitted, true, jacobian @ result.covariance @ jacobian.T


def compare(result: FitResult, truth: Robot) -> list[Quantity]:
    """Every gauge-free quantity of the fitted robot beside truth's (a robot with a [calibration]
    holding the true values, e.g. Plant.robot(nominal)), with sigmas from result.covariance."""
    fitted, true, covariance = _propagate(result, truth)
    sigma = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    out = []
    for (name, unit, value), (_, _, true_value), s in zip(fitted, true, sigma):
        scale = _SCALE[unit]
        out.append(Quantity(name, unit, value * scale, true_value * scale, float(s) * scale))
    return out


@dataclasses.dataclass
class Consistency:
    """The whole error vector (fitted - true) against its covariance."""

    distance2: float  # squared Mahalanobis distance
    dof: int  # independent quantities (the angles' errors sum to 0 once the gauge is out)
    p: float  # chance that a fit with a right covariance lands at least this far off


def consistency(result: FitResult, truth: Robot) -> Consistency:
    """The squared Mahalanobis distance of fitted - true over the quantities compare() gives,
    on the directions their covariance spans, and its chi-square tail probability."""
    from scipy import stats
    fitted, true, covariance = _propagate(result, truth)
    error = np.array([a[2] - b[2] for a, b in zip(fitted, true)])
    # In units of each quantity's sigma, so the rank cut below is scale-free (mm against rad).
    sigma = np.sqrt(np.maximum(np.diag(covariance), 1e-300))
    values, vectors = np.linalg.eigh(covariance / np.outer(sigma, sigma))
    kept = values > 1e-9 * values.max()
    projected = vectors[:, kept].T @ (error / sigma)
    distance2 = float(np.sum(projected ** 2 / values[kept]))
    dof = int(kept.sum())
    return Consistency(distance2, dof, float(stats.chi2.sf(distance2, dof)))


def z_limit(count: int, chance: float) -> float:
    """|z| that any of count correct Gaussian quantities exceeds with probability at most chance."""
    from scipy import stats
    return float(stats.norm.isf(chance / (2 * count)))


def verdict(result: FitResult, truth: Robot, chance: float = 1e-3) -> list[str]:
    """What is wrong with the fit against the truth (empty: it is consistent with its own
    uncertainty). Each of the two tests fails a fit with a right covariance with probability at
    most chance (both together at most twice that)."""
    quantities = compare(result, truth)
    check = consistency(result, truth)
    problems = []
    if check.p < chance:
        problems.append(f"the errors together are farther off than their covariance allows: chi-square "
                        f"{check.distance2:.1f} on {check.dof} degrees of freedom, p = {check.p:.1e} < {chance:g}")
    limit = z_limit(len(quantities), chance)
    for q in quantities:
        if abs(q.z) > limit:
            problems.append(f"{q.name} is {q.z:+.1f} sigma off its true value (limit {limit:.1f} for "
                            f"{len(quantities)} quantities)")
    return problems


def table(quantities: list[Quantity]) -> list[str]:
    """Lines of text: each quantity, its truth, the difference in sigmas."""
    lines = [f"  {'quantity':30s} {'fitted':>12s} {'true':>10s} {'1-sigma':>9s} {'off by':>8s}"]
    for q in quantities:
        lines.append(f"  {q.name:30s} {q.fitted:12.4f} {q.true:10.4f} {q.sigma:9.4f} {q.z:+7.2f} s"
                     + (f"  {q.unit}" if q.unit else ""))
    return lines
