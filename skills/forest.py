"""A fitted random forest flattened into arrays: fast single-grasp votes and safe storage.

scikit-learn's ``predict_proba`` spends milliseconds of per-call overhead on one sample; a
robot classifies one grasp at a time. :class:`FlatForest` holds every tree's nodes in
concatenated arrays and walks all trees at once, one tree level per numpy step, returning
exactly the forest's vote fractions (the mean of the trees' leaf class distributions).
Being plain arrays, it is also stored without pickle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from trusstouch.skills.errors import InputError

ARRAYS = ("left", "right", "feature", "threshold", "value_ptr", "value_class", "value", "roots")


class ForestFormatError(InputError):
    """Arrays that do not describe a valid flattened forest."""


@dataclass(frozen=True)
class FlatForest:
    """Trees as arrays. Node ``i`` is a leaf when ``left[i] == -1``. Leaf votes are sparse
    (a fully grown tree's leaves are mostly pure): node ``i``'s non-zero class fractions are
    ``value[value_ptr[i]:value_ptr[i + 1]]`` for classes ``value_class[...]``."""

    left: NDArray[np.int32]
    right: NDArray[np.int32]
    feature: NDArray[np.int32]
    threshold: NDArray[np.float64]
    value_ptr: NDArray[np.int64]
    value_class: NDArray[np.int32]
    value: NDArray[np.float64]
    roots: NDArray[np.int32]
    n_classes: int
    _step: NDArray[np.int32] = field(init=False, repr=False, compare=False)
    """(node, go right) -> next node; leaves step to themselves, so a walk can overrun."""

    def __post_init__(self) -> None:
        idx = np.arange(len(self.left), dtype=np.int32)
        leaf = self.left < 0
        step = np.column_stack([np.where(leaf, idx, self.left), np.where(leaf, idx, self.right)])
        object.__setattr__(self, "_step", step.astype(np.int32))

    @classmethod
    def from_sklearn(cls, forest: object) -> FlatForest:
        """Flatten a fitted ``RandomForestClassifier`` (single output)."""
        estimators = getattr(forest, "estimators_", None)
        if not estimators:
            raise ValueError("the forest is not fitted")
        lefts, rights, feats, thrs, counts, classes, values, roots = ([] for _ in range(8))
        offset = 0
        for est in estimators:
            t = est.tree_
            leaf = t.children_left == -1
            roots.append(offset)
            lefts.append(np.where(leaf, -1, t.children_left + offset))
            rights.append(np.where(leaf, -1, t.children_right + offset))
            feats.append(np.where(leaf, 0, t.feature))
            thrs.append(t.threshold)
            v = t.value[:, 0, :]
            p = v / v.sum(axis=1, keepdims=True)  # as DecisionTreeClassifier.predict_proba
            p[~leaf] = 0.0
            node, cls_ = np.nonzero(p)
            counts.append(np.bincount(node, minlength=t.node_count))
            classes.append(cls_)
            values.append(p[node, cls_])
            offset += t.node_count
        n_classes = int(estimators[0].tree_.value.shape[2])
        ptr = np.concatenate([[0], np.cumsum(np.concatenate(counts))])
        return cls(
            left=np.concatenate(lefts).astype(np.int32),
            right=np.concatenate(rights).astype(np.int32),
            feature=np.concatenate(feats).astype(np.int32),
            threshold=np.concatenate(thrs).astype(np.float64),
            value_ptr=ptr.astype(np.int64),
            value_class=np.concatenate(classes).astype(np.int32),
            value=np.concatenate(values).astype(np.float64),
            roots=np.asarray(roots, dtype=np.int32),
            n_classes=n_classes,
        )

    @property
    def n_trees(self) -> int:
        return len(self.roots)

    def validate(self, n_features: int) -> None:
        """Raise :class:`ForestFormatError` unless the arrays form a well-made forest."""
        n = len(self.left)
        if {len(self.right), len(self.feature), len(self.threshold)} != {n} or not len(self.roots):
            raise ForestFormatError("forest arrays disagree in length")
        if len(self.value_ptr) != n + 1 or len(self.value_class) != len(self.value):
            raise ForestFormatError("forest vote arrays disagree in length")
        split = self.left >= 0
        idx = np.flatnonzero(split)
        for child in (self.left[split], self.right[split]):
            if np.any((child <= idx) | (child >= n)):
                raise ForestFormatError("forest has child indices out of range")
        if np.any(self.right[~split] != -1):
            raise ForestFormatError("forest leaves have children")
        if np.any((self.feature[split] < 0) | (self.feature[split] >= n_features)):
            raise ForestFormatError(f"forest splits on features outside 0..{n_features - 1}")
        if np.any((self.roots < 0) | (self.roots >= n)):
            raise ForestFormatError("forest roots out of range")
        ptr = self.value_ptr
        if ptr[0] != 0 or ptr[-1] != len(self.value) or np.any(np.diff(ptr) < 0):
            raise ForestFormatError("forest vote pointers are not monotonic")
        if np.any(np.diff(ptr)[split] != 0) or np.any(np.diff(ptr)[~split] == 0):
            raise ForestFormatError("forest votes sit on split nodes or leaves lack votes")
        if np.any((self.value_class < 0) | (self.value_class >= self.n_classes)):
            raise ForestFormatError("forest votes name classes out of range")
        if not (np.isfinite(self.threshold[split]).all() and np.isfinite(self.value).all()):
            raise ForestFormatError("forest has non-finite thresholds or votes")
        sums = np.add.reduceat(self.value, ptr[:-1][~split]) if len(self.value) else np.zeros(0)
        if not np.allclose(sums, 1.0):
            raise ForestFormatError("forest leaves' votes do not sum to one")

    def _leaves(self, X: NDArray[np.float64]) -> NDArray[np.int32]:
        """The leaf every tree reaches for one sample (trees) or each row of ``X`` (rows,
        trees)."""
        node = self.roots
        flat, row_start = X, None
        if X.ndim == 2:  # the rows' features, end to end; each row's offset into them
            node = np.broadcast_to(node, (len(X), self.n_trees))
            flat, row_start = X.ravel(), np.arange(0, X.size, X.shape[1])[:, None]
        step, feature, threshold = self._step, self.feature, self.threshold
        while True:
            at = feature[node]
            if row_start is not None:
                at += row_start
            nxt = step[node, (flat[at] > threshold[node]).view(np.int8)]
            if np.array_equal(nxt, node):
                return node
            node = nxt

    def _votes(self, leaves: NDArray[np.int32]) -> NDArray[np.float64]:
        """Each row's summed sparse leaf votes over the trees, divided by their number."""
        leaves = leaves.reshape(-1, self.n_trees)
        start = self.value_ptr[leaves].ravel()
        length = self.value_ptr[leaves + 1].ravel() - start
        total = int(length.sum())
        # Gather every reached leaf's sparse votes, row by row and trees in order within a
        # row (as sklearn sums them), each row's classes in a bin range of its own.
        idx = np.repeat(start - np.concatenate([[0], np.cumsum(length)[:-1]]), length)
        idx += np.arange(total)
        row = np.repeat(np.arange(len(leaves)), length.reshape(leaves.shape).sum(axis=1))
        summed = np.bincount(
            row * self.n_classes + self.value_class[idx],
            weights=self.value[idx],
            minlength=len(leaves) * self.n_classes,
        )
        return np.asarray(summed.reshape(len(leaves), self.n_classes) / self.n_trees)

    def vote_fractions(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The forest's class probabilities for one sample (``predict_proba`` of one row)."""
        return self._votes(self._leaves(np.asarray(x, dtype=np.float64))).reshape(-1)

    def predict_proba(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Vote fractions for many samples (rows of ``X``), all walked at once."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2:
            raise InputError(f"expected a 2-D array of samples, got shape {X.shape}")
        if not len(X):
            return np.zeros((0, self.n_classes))
        return self._votes(self._leaves(X))

    def arrays(self) -> dict[str, NDArray[np.generic]]:
        return {name: getattr(self, name) for name in ARRAYS}

    @classmethod
    def from_arrays(
        cls, arrays: dict[str, NDArray[np.generic]], n_classes: int, n_features: int
    ) -> FlatForest:
        """Rebuild (and validate) a forest stored with :meth:`arrays`."""
        kinds = {"threshold": np.float64, "value": np.float64, "value_ptr": np.int64}
        try:
            kw: dict[str, Any] = {
                k: np.asarray(arrays[k], dtype=kinds.get(k, np.int32)) for k in ARRAYS
            }
        except KeyError as e:
            raise ForestFormatError(f"forest array {e} is missing") from None
        forest = cls(**kw, n_classes=int(n_classes))
        forest.validate(n_features)
        return forest
