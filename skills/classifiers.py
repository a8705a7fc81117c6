"""The classifiers the thesis compared, and one evaluation of one of them on one split.

k-NN, LDA, a multiclass SVM, Gaussian Naive Bayes and a Random Forest (bagged trees).
The SVM is scikit-learn's ``SVC``, which combines one-vs-one binary SVMs: the one-vs-one
error-correcting output code design (MATLAB ``fitcecoc``'s default, as in the thesis).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.ensemble import RandomForestClassifier
from sklearn.metrics import accuracy_score, precision_recall_fscore_support
from sklearn.model_selection import StratifiedShuffleSplit
from sklearn.naive_bayes import GaussianNB
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from trusstouch.skills.errors import InputError

CLASSIFIERS: dict[str, Callable[[int], Any]] = {
    "k-NN": lambda seed: make_pipeline(StandardScaler(), KNeighborsClassifier(n_neighbors=5)),
    "LDA": lambda seed: LinearDiscriminantAnalysis(),
    "SVM (ECOC)": lambda seed: make_pipeline(StandardScaler(), SVC(C=10.0, gamma="scale")),
    "Naive Bayes": lambda seed: GaussianNB(),
    "Random Forest": lambda seed: RandomForestClassifier(
        n_estimators=100, random_state=seed, n_jobs=1
    ),
}
"""Name -> factory taking a seed: fresh, unfitted estimators with the study's settings."""


def make_classifier(name: str, seed: int = 0) -> Any:
    try:
        return CLASSIFIERS[name](seed)
    except KeyError:
        raise InputError(f"unknown classifier {name!r}; known: {list(CLASSIFIERS)}") from None


def split_indices(
    y: NDArray[Any], round_: int, seed: int, test_size: float = 0.1
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The stratified train/test split of one study round (a function of round and seed).

    The test part holds ``test_size`` of the grasps, and at least one grasp of every class.
    """
    n_classes = len(np.unique(y))
    n_test = max(int(np.ceil(test_size * len(y))), n_classes)
    if len(y) - n_test < n_classes:
        raise InputError(
            f"{len(y)} grasps over {n_classes} classes cannot be split into stratified train "
            "and test parts: collect more grasps per (member, AoA)"
        )
    state = int(np.random.SeedSequence([seed, round_]).generate_state(1)[0])
    sss = StratifiedShuffleSplit(n_splits=1, test_size=n_test, random_state=state)
    train, test = next(sss.split(np.zeros(len(y)), y))
    return train, test


@dataclass(frozen=True)
class Evaluation:
    """One classifier on one split: the thesis's four metrics and its two times."""

    accuracy: float
    precision: float
    recall: float
    f1: float
    train_s: float
    classify_ms_per_grasp: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def evaluate(
    name: str,
    X: NDArray[np.float64],
    y: NDArray[Any],
    train: NDArray[np.intp],
    test: NDArray[np.intp],
    seed: int = 0,
) -> Evaluation:
    """Fit ``name`` on ``train`` rows and score it on ``test`` rows (macro averages)."""
    clf = make_classifier(name, seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # LDA's collinearity warning on always-zero pads
        t0 = time.perf_counter()
        clf.fit(X[train], y[train])
        t1 = time.perf_counter()
        pred = clf.predict(X[test])
        t2 = time.perf_counter()
    p, r, f, _ = precision_recall_fscore_support(y[test], pred, average="macro", zero_division=0)
    return Evaluation(
        accuracy=float(accuracy_score(y[test], pred)),
        precision=float(p),
        recall=float(r),
        f1=float(f),
        train_s=t1 - t0,
        classify_ms_per_grasp=1000.0 * (t2 - t1) / len(test),
    )
