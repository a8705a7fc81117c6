"""The Recognise-beam subtree: grasp -> classify -> (confident? done : choose next AoA ->
release -> rotate -> regrasp), within a grasp budget."""

from __future__ import annotations

import py_trees

from trusstouch.bt.behaviours import (
    NAMESPACE,
    ChooseNextAoA,
    ClassifyAndUpdate,
    Grasp,
    IsConfident,
    PublishResult,
    Release,
    Rotate,
    StartRecognition,
    UntilConfident,
)
from trusstouch.bt.params import Budget, Confidence, Seconds, Seed, checked


@checked
def create_recognise_beam_subtree(
    name: str = "Recognise beam",
    model_path: str | None = None,
    policy: str = "info_gain",
    confidence: Confidence = 0.99,
    budget: Budget = 8,
    timeout_s: Seconds = 5.0,
    seed: Seed = 0,
) -> py_trees.behaviour.Behaviour:
    """Recognise the member in the gripper. On SUCCESS ``/recognise_beam/`` holds ``member``,
    ``aoa_deg``, ``confidence``, ``grasps`` and ``history`` and the gripper holds the member;
    on FAILURE ``/recognise_beam/failure`` says why (budget spent, driver timeout, sensor
    fault). Set up with ``gripper=``, ``clock=`` (for simulated time) and ``model=``."""
    ns = NAMESPACE
    regrasp = py_trees.composites.Sequence(
        "Regrasp",
        memory=True,
        children=[
            ChooseNextAoA(namespace=ns),
            Release(timeout_s=timeout_s, namespace=ns),
            Rotate(timeout_s=timeout_s, namespace=ns),
        ],
    )
    decide = py_trees.composites.Selector(
        "Confident or regrasp",
        memory=False,
        children=[
            IsConfident(namespace=ns),
            regrasp,
        ],
    )
    attempt = py_trees.composites.Sequence(
        "Grasp and classify",
        memory=True,
        children=[
            Grasp(timeout_s=timeout_s, namespace=ns),
            ClassifyAndUpdate(namespace=ns),
            decide,
        ],
    )
    return py_trees.composites.Sequence(
        name,
        memory=True,
        children=[
            StartRecognition(
                namespace=ns,
                model_path=model_path,
                policy=policy,
                confidence=confidence,
                budget=budget,
                seed=seed,
            ),
            UntilConfident("Until confident", attempt, namespace=ns),
            PublishResult(namespace=ns),
        ],
    )
