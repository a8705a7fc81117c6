"""The recogniser: a pure, step-wise object that the behaviour tree wraps.

rec.start()
while not rec.done:
    rec.observe(grasp())            # belief update, then the policy's next shift
    if not rec.done:
        rotate(rec.next_shift_deg)  # the next observe() predicts the belief through it
rec.result
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trusstouch.skills.belief import Belief
from trusstouch.skills.catalogue import wrap_aoa
from trusstouch.skills.errors import InputError
from trusstouch.skills.model import OpenSet
from trusstouch.skills.policies import Policy
from trusstouch.skills.sensor_model import SensorModel
from trusstouch.skills.tactile import Observation

TOP_VOTES = 5


@dataclass(frozen=True)
class GraspStep:
    """One grasp of a recognition, as the recogniser saw and decided it."""

    shift_deg: float
    """Rotation made before this grasp (0 for the first)."""
    top_votes: tuple[tuple[str, float], ...]
    member_marginal: dict[str, float]
    best_member: str
    best_aoa_deg: float
    confidence: float
    """The best member's probability: its posterior times :attr:`known`."""
    next_shift_deg: float | None
    scores: dict[float, float]
    """The policy's score of each candidate shift for the next grasp (empty when done)."""
    belief: NDArray[np.float64]
    """The posterior after this grasp (members x AoAs), for figures."""
    known: float = 1.0
    """The probability that the member is one the model knows (the open-set test; 1 for a
    model without one)."""


@dataclass(frozen=True)
class RecognitionResult:
    member: str
    aoa_deg: float
    """The AoA at the last grasp."""
    initial_aoa_deg: float
    """The AoA at the first grasp (``aoa_deg`` less every rotation made since)."""
    confidence: float
    grasps: int
    reason: str
    """``confident``, ``budget``, or ``unknown``: the grasps fit no member the model knows
    (the budget is spent and the open-set test finds an unknown member more probable than
    a known one, or the mean evidence is below the model's floor; for a model without the
    test, the floor alone, at any stop), whatever the belief's best member. A recognition
    stops ``confident`` only when the best member's posterior times the probability that
    the member is known reaches the threshold, so doubt about the member set costs grasps,
    not a confident answer."""
    history: tuple[GraspStep, ...]
    evidence: float = 0.0
    """The mean log-evidence per grasp: how well the belief predicted each grasp."""
    known: float = 1.0
    """The probability that the member is one the model knows (see :class:`GraspStep`)."""


class RecognitionError(RuntimeError):
    """The recogniser was driven out of order (observing when done, no start)."""


class Recogniser:
    """Recognise one member from successive grasps; stops when the member is certain."""

    def __init__(
        self,
        sensor: SensorModel,
        policy: Policy,
        confidence: float = 0.99,
        budget: int = 8,
        reachable_shifts_deg: Sequence[float] | None = None,
        seed: int | np.random.SeedSequence = 0,
    ) -> None:
        if not 0.0 < confidence < 1.0:
            raise InputError(f"confidence must lie in (0, 1), got {confidence}")
        if budget < 1:
            raise InputError(f"the grasp budget must be at least 1, got {budget}")
        self.sensor = sensor
        self.policy = policy
        self.confidence = confidence
        self.budget = budget
        self.seed = seed
        self._reachable = self._check_shifts(reachable_shifts_deg)
        self._belief: Belief | None = None
        self._history: list[GraspStep] = []
        self._evidence: list[float] = []
        self._known_log_odds = np.inf
        self._pending = 0.0
        self._next: float | None = None
        self._reason: str | None = None
        self._rng = np.random.default_rng(seed)

    def _check_shifts(self, shifts: Sequence[float] | None) -> tuple[float, ...]:
        step = float(self.sensor.aoas_deg[1] - self.sensor.aoas_deg[0])
        if shifts is None:
            return tuple(float(a) for a in self.sensor.aoas_deg if not np.isclose(a, 0.0))
        out = tuple(float(wrap_aoa(s)) for s in shifts)
        bad = [s for s in out if not np.isclose(s / step, round(s / step))]
        if bad:
            raise InputError(f"shifts {bad} are not multiples of the {step} deg AoA grid")
        return out

    def _open_set(self) -> OpenSet | None:
        """The model's open-set test; a model without an evidence floor has no open-set
        check at all (as the models made before either)."""
        model = self.sensor.model
        return model.open_set if model.evidence_floor is not None else None

    def set_reachable(self, shifts_deg: Sequence[float]) -> None:
        """The rotations the arm can make from here (a truss blocks the others)."""
        self._reachable = self._check_shifts(shifts_deg)

    def start(self) -> None:
        self._belief = self.sensor.new_belief()
        self._history = []
        self._evidence = []
        open_set = self._open_set()
        self._known_log_odds = open_set.prior_log_odds if open_set is not None else np.inf
        self._pending = 0.0
        self._next = None
        self._reason = None
        self._rng = np.random.default_rng(self.seed)
        self.policy.reset()

    @property
    def belief(self) -> Belief:
        if self._belief is None:
            raise RecognitionError("start() the recogniser first")
        return self._belief

    @property
    def grasps(self) -> int:
        """Grasps observed since ``start()``."""
        return len(self._history)

    @property
    def done(self) -> bool:
        return self._reason is not None

    @property
    def next_shift_deg(self) -> float | None:
        """The rotation to make before the next grasp (None when done)."""
        return None if self.done else self._next

    @property
    def evidence(self) -> float:
        """The mean log-evidence per grasp so far (see :class:`RecognitionResult`)."""
        return float(np.mean(self._evidence)) if self._evidence else 0.0

    @property
    def last_evidence(self) -> float:
        """The log-evidence of the last grasp."""
        if not self._evidence:
            raise RecognitionError("no grasp observed yet")
        return self._evidence[-1]

    @property
    def known(self) -> float:
        """The probability that the member is one the model knows (1 without a test)."""
        return float(1.0 / (1.0 + np.exp(-self._known_log_odds)))

    def observe(self, obs: Observation) -> None:
        """Take one grasp made after the last commanded rotation."""
        x = self.sensor.model.features(obs)  # validates the frame: a NaN raises SensorFault
        self.observe_votes(self.sensor.model.forest.vote_fractions(x), x)

    def observe_votes(
        self, votes: NDArray[np.float64], x: NDArray[np.float64] | None = None
    ) -> None:
        """As :meth:`observe`, from the forest's votes already computed."""
        belief = self.belief
        if self.done:
            raise RecognitionError("the recognition is finished; start() a new one")
        shift = self._pending
        if self._history:
            belief.predict(shift)
        evidence = belief.update(self.sensor.grid_likelihood(votes, x))
        self._evidence.append(evidence)
        open_set = self._open_set()
        if open_set is not None:
            self._known_log_odds += open_set.log_ratio(evidence, first=not self._history)
        known = self.known
        marginal = belief.member_marginal()
        m, a = belief.best()
        conf = float(marginal[m]) * known
        decision_shift: float | None = None
        scores: dict[float, float] = {}
        last = len(self._history) + 1 >= self.budget
        if conf >= self.confidence:
            self._reason = "confident"
        elif last:
            self._reason = "unknown" if open_set is not None and known < 0.5 else "budget"
        floor = self.sensor.model.evidence_floor
        checked = self._reason == "budget" or (open_set is None and self._reason is not None)
        if checked and floor is not None and self.evidence < floor:
            self._reason = "unknown"
        if self._reason is None and not self._reachable:
            decision_shift = 0.0  # nowhere to turn: grasp again where it is
            self._pending = 0.0
        elif self._reason is None:
            d = self.policy.choose(belief, votes, self.sensor, self._reachable, self._rng)
            decision_shift, scores = d.shift_deg, d.scores
            self._pending = decision_shift
        self._next = decision_shift
        top = np.argsort(-votes)[:TOP_VOTES]
        self._history.append(
            GraspStep(
                shift_deg=shift if self._history else 0.0,
                top_votes=tuple((str(self.sensor.model.classes[i]), float(votes[i])) for i in top),
                member_marginal={
                    mm: float(p) for mm, p in zip(belief.members, marginal, strict=True)
                },
                best_member=belief.members[m],
                best_aoa_deg=float(belief.aoas_deg[a]),
                confidence=conf,
                next_shift_deg=decision_shift,
                scores=scores,
                belief=belief.p.copy(),
                known=known,
            )
        )

    @property
    def result(self) -> RecognitionResult:
        if not self._history:
            raise RecognitionError("no grasp observed yet")
        last = self._history[-1]
        turned = sum(s.shift_deg for s in self._history)
        return RecognitionResult(
            member=last.best_member,
            aoa_deg=last.best_aoa_deg,
            initial_aoa_deg=float(wrap_aoa(last.best_aoa_deg - turned)),
            confidence=last.confidence,
            grasps=len(self._history),
            reason=self._reason or "in progress",
            history=tuple(self._history),
            evidence=self.evidence,
            known=self.known,
        )
