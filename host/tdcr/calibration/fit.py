"""Fitting a calibration: robust bounded least squares with priors, cross-validation by motion, and the choice among candidate models.

Residuals: the tip error of every measured axis in units of the noise (first NOISE, a fraction
of the robot's length, then the robust RMS the fit shows, refitted until they agree; where the
pull readings have an error of their own, data.py's pull_sigma, each sample's tip error is
whitened by its covariance noise^2 I + J_p diag(pull_sigma^2) J_p^T, J_p = d tip / d pulls), under
soft-L1 (quadratic up to ROBUST_SCALE of them, linear beyond, so a mis-tracked frame cannot drag
the fit), plus one Gaussian prior residual per parameter, (value - nominal) / prior. Count
readings with approach directions (a tdcr recording) add one unknown of the data, the
actuators' overshoot past their readings (data.py), fitted and marginalised with the rest. Each
parameter's 1-sigma comes from the posterior covariance (J^T J / s^2 + prior^-2)^-1, J the
loss-weighted Jacobian of the data rows, s the noise: an honest spread when the model is right,
too small when it is not (the report also gives each parameter's range over the
cross-validation fits). Combinations of parameters whose posterior spread is still most of
their prior's are reported as not seen by the data.

The model is chosen by what it predicts on motions it was not fitted on: each candidate is
fitted on all motion classes but one and predicts the one left out; the simplest candidate
whose mean held-out error is within SELECTION_TOLERANCE of the best wins, and is refitted on
everything.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from threadpoolctl import threadpool_limits

from tdcr.calibration.data import Dataset, motion_class
from tdcr.calibration.model import CANDIDATES, CalibrationModel, ModelSpec, initial_frame, robot_length
from tdcr.errors import UsageError
from tdcr.robot import Robot

NOISE = 0.01  # of the robot's length: the first guess of the residual unit (~2 mm for 0.19 m)
NOISE_FLOOR = 1e-5  # of the length: no tracker is better
ROBUST_SCALE = 2.0  # residual units: beyond, soft-L1 weighs errors linearly
SELECTION_TOLERANCE = 0.02  # a richer model must predict held-out motions 2 % better to be chosen
MIN_SAMPLES = 10
# The readings' overshoot (fit's nuisance unknown): prior 1-sigma and bound in reading steps (a
# controller's coast is a fraction of a count, a worn lead screw's backlash a few).
OVERSHOOT_PRIOR = 2.0
OVERSHOOT_BOUND = 10.0
TIME_BLOCKS = 4  # folds for data without motion labels or several files
# Cross-validation only predicts held-out samples: on ftdcr_v4 its held-out errors with this
# tolerance agree with a 1e-10 fit's to 0.01 mm, at two thirds of the evaluations.
CV_TOLERANCE = 1e-6
# ... and a candidate that has not converged in this many evaluations per round (a model that
# fits the data badly crawls along a valley) is judged where it got to.
CV_EVALUATIONS = 60
CV_ROUNDS = 2


@dataclass
class FitResult:
    """One fitted candidate."""

    model: CalibrationModel
    x: np.ndarray  # parameter values
    sigma: np.ndarray  # their 1-sigma uncertainty
    robot: Robot  # the calibrated robot
    errors: np.ndarray  # (M,) m, tip error of every fitted sample
    seconds: float
    evaluations: int
    message: str
    prior_bound: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # held by its prior
    # Combinations of parameters the data did not pin (their priors did): weights by parameter
    # index, a unit vector in prior-scaled units, e.g. one segment's three offsets together.
    unseen: list[dict[int, float]] = field(default_factory=list)
    noise: float = 0.0  # m, the residual unit the data showed (robust RMS of the tip error per axis)
    covariance: np.ndarray | None = None  # posterior covariance of x (sigma is its diagonal's root)
    # m: how far past its reading each actuator rests in the direction it last moved (data.py),
    # found with x when the data has count readings and their approach directions, else 0
    overshoot: float = 0.0
    overshoot_sigma: float = 0.0

    def true_pulls(self, data: Dataset) -> np.ndarray:
        """The pulls of data (the same robot and controllers) with the fitted overshoot applied."""
        return data.pulls + self.overshoot * data.approach

    @property
    def spec(self) -> ModelSpec:
        return self.model.spec


@dataclass
class CrossValidation:
    """Held-out predictions of one candidate: every sample predicted by a fit that never saw its class."""

    spec: ModelSpec
    groups: list[str]  # (M,) the fold of every sample
    errors: np.ndarray  # (M,) m
    fold_parameters: dict[str, np.ndarray]  # fold -> parameter vector fitted without it
    seconds: float

    @property
    def mean(self) -> float:
        return float(np.mean(self.errors))

    def by_group(self) -> dict[str, np.ndarray]:
        out: dict[str, list[float]] = {}
        for g, e in zip(self.groups, self.errors):
            out.setdefault(g, []).append(float(e))
        return {g: np.array(v) for g, v in out.items()}


@dataclass
class Calibration:
    """The outcome of `tdcr calibrate fit`: the chosen fit and what chose it."""

    fit: FitResult
    validations: list[CrossValidation]
    data: Dataset
    seconds: float

    @property
    def chosen(self) -> CrossValidation | None:
        return next((v for v in self.validations if v.spec == self.fit.spec), None)


def tip_errors(predicted: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Distance (M,) over the axes the tracker measured."""
    diff = np.where(np.isfinite(measured), predicted - measured, 0.0)
    return np.sqrt((diff ** 2).sum(axis=1))


def _residual_scale(result, data_rows: int, parameters: int) -> float:
    """RMS of the data residuals (in their units) per degree of freedom, each weighted as the
    robust loss weighs it: what the fit counts as the noise."""
    residual = result.fun[:data_rows]
    weights = 1.0 / np.sqrt(1.0 + residual ** 2 / ROBUST_SCALE ** 2)
    return math.sqrt(max(float(np.sum(weights * residual ** 2)) / max(data_rows - parameters, 1), 1e-30))


def _unseen(covariance: np.ndarray, priors: np.ndarray) -> list[dict[int, float]]:
    """Directions in which the posterior spread is still most of the prior's: eigenvectors of
    the prior-scaled covariance with eigenvalue > 0.5, each as its weights above 0.2."""
    scaled = covariance / np.outer(priors, priors)
    values, vectors = np.linalg.eigh(scaled)
    out = []
    for value, vector in sorted(zip(values, vectors.T), key=lambda pair: -pair[0]):
        if value <= 0.5:
            break
        vector = vector * np.sign(vector[np.argmax(np.abs(vector))])
        out.append({int(i): float(vector[i]) for i in np.flatnonzero(np.abs(vector) > 0.2)})
    return out


def _uncertainty(result, data_rows: int, priors: np.ndarray) -> tuple[np.ndarray, np.ndarray, list, np.ndarray]:
    """1-sigma of each parameter, which ones their prior rather than the data held, the unseen
    combinations and the covariance.

    Posterior covariance (J_d^T J_d / s^2 + diag(1/prior^2))^-1: J_d the loss-weighted data
    rows of the Jacobian at the solution, s^2 their residual variance per degree of freedom (the
    real noise, in residual units). A direction the data cannot see (the frame's turn about the
    base z against every tendon angle turning with it) keeps its prior's spread instead of
    shrinking with the data's noise."""
    j = result.jac[:data_rows]
    scale2 = _residual_scale(result, data_rows, len(priors)) ** 2
    information = j.T @ j / scale2 + np.diag(1.0 / priors ** 2)
    try:
        covariance = np.linalg.inv(information)
    except np.linalg.LinAlgError:
        return (np.full(len(priors), np.inf), np.ones(len(priors), dtype=bool), [],
                np.diag(np.full(len(priors), np.inf)))
    variance = np.maximum(np.diag(covariance), 0.0)
    return np.sqrt(variance), variance / priors ** 2 > 0.5, _unseen(covariance, priors), covariance


def _pull_jacobian(model: CalibrationModel, x: np.ndarray, pulls: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """d(tips)/d(pulls) (M, 3, actuators) by central differences (a slack cable's column is 0)."""
    columns = []
    for k in range(pulls.shape[1]):
        moved = np.zeros_like(pulls)
        moved[:, k] = step
        columns.append((model.predict(x, pulls + moved) - model.predict(x, pulls - moved)) / (2 * step))
    return np.stack(columns, axis=2)


def _whitening(model: CalibrationModel, x: np.ndarray, data: Dataset, measured: np.ndarray,
               noise: float) -> np.ndarray | None:
    """(M, 3, 3) W with W C W^T = I for each sample's tip covariance C = noise^2 I + J_p
    diag(pull_sigma^2) J_p^T over its measured axes (an unmeasured axis: identity, kept apart so
    it never mixes into a measured one); None when every pull is exact (W = I / noise)."""
    if not np.any(data.pull_sigma > 0):
        return None
    j = _pull_jacobian(model, x, data.pulls)
    covariance = np.einsum("mia,m,mja->mij", j, data.pull_sigma ** 2, j)
    apart = ~measured[:, :, None] | ~measured[:, None, :]
    covariance[apart] = 0.0
    covariance += noise ** 2 * np.eye(3)[None]
    covariance[:, [0, 1, 2], [0, 1, 2]] = np.where(measured, covariance[:, [0, 1, 2], [0, 1, 2]], 1.0)
    return np.linalg.inv(np.linalg.cholesky(covariance))


def _robust_loss(data_rows: int):
    """scipy's soft-L1 at ROBUST_SCALE on the data rows, plain squares on the prior rows: a
    prior is Gaussian, and a robust loss on it would let a parameter escape it as far as the
    data likes (scipy applies one loss to every row, hence this callable)."""
    c2 = ROBUST_SCALE ** 2

    def loss(z: np.ndarray) -> np.ndarray:
        out = np.empty((3, len(z)))
        t = 1.0 + z[:data_rows] / c2
        root = np.sqrt(t)
        out[0, :data_rows] = 2.0 * c2 * (root - 1.0)
        out[1, :data_rows] = 1.0 / root
        out[2, :data_rows] = -0.5 / (c2 * t * root)
        out[0, data_rows:] = z[data_rows:]
        out[1, data_rows:] = 1.0
        out[2, data_rows:] = 0.0
        return out

    return loss


def fit(robot: Robot, data: Dataset, spec: ModelSpec, tolerance: float = 1e-10,
        evaluations: int = 200, rounds: int = 3) -> FitResult:
    """Fit one candidate model to all of data, from the nominal robot and a Kabsch frame.
    tolerance: scipy's ftol, xtol and gtol; evaluations: its max_nfev per round; rounds: fits
    at most, each weighing the data by the noise the one before showed (cross-validation,
    which only predicts, uses less of all three)."""
    if len(data) < MIN_SAMPLES:
        raise UsageError(f"{data.source}: {len(data)} samples; a calibration needs at least {MIN_SAMPLES}")
    started = time.perf_counter()
    model = CalibrationModel(robot, spec, initial_frame(robot, data.pulls, data.tips))
    noise = NOISE * robot_length(model.nominal)
    measured = np.isfinite(data.tips)
    if measured.sum() < len(model.parameters):
        raise UsageError(f"{data.source}: {measured.sum()} measured coordinates for "
                         f"{len(model.parameters)} parameters")
    target = np.where(measured, data.tips, 0.0)
    x0, priors = model.x0, model.priors
    lower, upper = model.bounds
    # Strictly inside the bounds: scipy's trust region scales a variable's steps by its distance
    # to a bound, so one that starts on it (a stretch of 0) never moves.
    inset = 1e-3 * (upper - lower)
    initial = np.clip(x0, lower + inset, upper - inset)
    pulls = data.pulls
    # The readings' overshoot (data.py): one more unknown, true pull = reading + overshoot x
    # approach, fitted with the rest and marginalised in their covariance. It is the data's (how
    # the controllers stop), not the robot's, so it goes in no robot file.
    step = float(np.max(data.pull_sigma)) * math.sqrt(12.0)
    overshoot = bool(step > 0 and np.any(data.approach))
    if overshoot:
        x0 = np.append(x0, 0.0)
        priors = np.append(priors, OVERSHOOT_PRIOR * step)
        lower = np.append(lower, -OVERSHOOT_BOUND * step)
        upper = np.append(upper, OVERSHOOT_BOUND * step)
        initial = np.append(initial, 0.0)
    count = len(model.parameters)
    whitening = None  # per round, at where the round starts: see _whitening

    def true_pulls(z):
        return pulls + z[count] * data.approach if overshoot else pulls

    def residuals(z):
        error = model.predict(z[:count], true_pulls(z)) - target
        error = error / noise if whitening is None else np.einsum("mij,mj->mi", whitening, error)
        return np.concatenate([error[measured], (z - x0) / priors])

    def jacobian(z):
        j = model.jacobian(z[:count], true_pulls(z))
        if overshoot:
            # d tips / d overshoot: the pulls' derivative along each sample's approach directions.
            x, at, h = z[:count], true_pulls(z), 1e-6
            along = (model.predict(x, at + h * data.approach) - model.predict(x, at - h * data.approach)) / (2 * h)
            j = np.concatenate([j, along[:, :, None]], axis=2)
        j = j / noise if whitening is None else np.einsum("mij,mjp->mip", whitening, j)
        return np.concatenate([j[measured], np.diag(1.0 / priors)])

    rows = int(measured.sum())
    budget, evaluations = evaluations, 0
    # The matrices are small (an SVD of rows x parameters per step): BLAS threads only contend,
    # and on a busy 2-core machine make each step ~5x slower.
    with threadpool_limits(limits=1):
        for _ in range(rounds):
            whitening = _whitening(model, initial[:count], data, measured, noise)
            result = least_squares(residuals, initial, jac=jacobian, bounds=(lower, upper),
                                   loss=_robust_loss(rows), x_scale=priors, max_nfev=budget,
                                   ftol=tolerance, xtol=tolerance, gtol=tolerance)
            evaluations += int(result.nfev)
            # Weigh the data by the noise it shows, so the priors count as much as they should
            # against it: with a tracker far better than NOISE they would otherwise bias the
            # fit beyond its own uncertainty; with a worse model, hold it more.
            ratio = _residual_scale(result, rows, len(priors))
            if abs(math.log(ratio)) < math.log(1.2):
                break
            noise = max(noise * ratio, NOISE_FLOOR * robot_length(model.nominal))
            initial = result.x
    sigma, prior_bound, unseen, covariance = _uncertainty(result, rows, priors)
    x = result.x[:count]
    errors = tip_errors(model.predict(x, true_pulls(result.x)), data.tips)
    fitted = FitResult(model, x, sigma[:count], model.robot(x), errors, time.perf_counter() - started,
                       evaluations, str(result.message), prior_bound[:count],
                       [u for u in unseen if count not in u], noise, covariance[:count, :count])
    if overshoot:
        fitted.overshoot, fitted.overshoot_sigma = float(result.x[count]), float(sigma[count])
    return fitted


def folds(data: Dataset) -> list[str]:
    """The fold of every sample: its motion class when the data names motions (more than one),
    else its file when there are several, else one of TIME_BLOCKS contiguous blocks of time."""
    classes = [motion_class(label) if label else "" for label in data.labels]
    if all(classes) and len(set(classes)) > 1:
        return classes
    if len(set(data.files)) > 1:
        return list(data.files)
    order = np.argsort(data.times, kind="stable")
    block = np.empty(len(data), dtype=int)
    block[order] = np.arange(len(data)) * TIME_BLOCKS // max(len(data), 1)
    return [f"time block {b + 1}" for b in block]


def cross_validate(robot: Robot, data: Dataset, spec: ModelSpec, groups: list[str] | None = None
                   ) -> CrossValidation:
    """Leave one group out: fit on the others (from the nominal robot: a start from any fit that
    saw the held-out motion would leak it), predict it."""
    started = time.perf_counter()
    groups = folds(data) if groups is None else groups
    names = list(dict.fromkeys(groups))
    if len(names) < 2:
        raise UsageError(f"{data.source}: cross-validation needs at least 2 motion classes, files or blocks")
    labels = np.array(groups)
    errors = np.zeros(len(data))
    parameters = {}
    for name in names:
        held = labels == name
        train = data.subset(np.flatnonzero(~held))
        test = data.subset(np.flatnonzero(held))
        result = fit(robot, train, spec, CV_TOLERANCE, CV_EVALUATIONS, CV_ROUNDS)
        errors[held] = tip_errors(result.model.predict(result.x, result.true_pulls(test)), test.tips)
        parameters[name] = result.x
    return CrossValidation(spec, groups, errors, parameters, time.perf_counter() - started)


def choose(validations: list[CrossValidation]) -> CrossValidation:
    """The simplest candidate within SELECTION_TOLERANCE of the best held-out mean error
    (candidates are given simplest first)."""
    best = min(v.mean for v in validations)
    return next(v for v in validations if v.mean <= best * (1.0 + SELECTION_TOLERANCE))


def calibrate(robot: Robot, data: Dataset, candidates: tuple[ModelSpec, ...] = CANDIDATES) -> Calibration:
    """Cross-validate the candidates (when there are several), simplest first, fit the chosen one
    on all data. Each candidate adds terms to the one before, so the ladder stops at the first
    that predicts held-out motions worse than the best so far: what it adds does not generalize,
    and the richer ones after it carry the same."""
    started = time.perf_counter()
    validations = []
    spec = candidates[0]
    if len(candidates) > 1:
        groups = folds(data)
        for candidate in candidates:
            validations.append(cross_validate(robot, data, candidate, groups))
            if len(validations) > 1 and validations[-1].mean > min(v.mean for v in validations[:-1]):
                break
        spec = choose(validations).spec
    result = fit(robot, data, spec)
    return Calibration(result, validations, data, time.perf_counter() - started)
