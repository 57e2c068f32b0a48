"""``pct``: a random forest of predictive clustering trees for hierarchical multi-label
classification (HMLC), as CLUS does it (seed 000 section 3.7, eq. 11-14).

A class hierarchy is data (:class:`Hierarchy`): node paths such as ``x/x-/6`` (level 1 ``x``,
level 2 ``x-``, level 3 ``6``). An example labelled with a node belongs to all its ancestors,
so its label vector ``l`` (eq. 11-12) has a 1 at the node and at every ancestor.

Training (per tree: a bootstrap sample of the rows; per node: ``floor(sqrt(n_features)) + 1``
features drawn at random) picks the split that most reduces the variance of eq. 13,
``Var(E) = 1/|E| sum_k d(l_k, mean l)^2``, with the weighted Euclidean distance of eq. 14,
``d(l1, l2)^2 = sum_i w(c_i) (l1_i - l2_i)^2`` and ``w(c) = w0^depth(c)`` (``w0 = 0.75``;
level-1 classes have depth 1). For binary labels ``|E| Var(E) = sum_i w_i (n_i - n_i^2/|E|)``
(``n_i`` examples of class ``i``), so one cumulative sum per candidate feature scores every
threshold at once (vectorised split search). A leaf predicts the mean label vector of its
examples; the forest averages its trees.

**Hierarchy-consistent by construction**: every training label vector has ``l_child <=
l_parent``; a mean of such vectors keeps the inequality (the child's count never exceeds the
parent's, over the same examples, and rounding is monotone), and so does the average over
trees. :meth:`PCTClassifier.predict_proba` also clamps each class to its parent's probability,
a no-op kept so that the guarantee does not rest on the float argument alone.

**Label path rule**: start at the root; at level 1 take the most probable class (every example
has one); then, while the current class has children, descend to the most probable child if its
probability is at least ``threshold`` (0.5 by default: CLUS's thresholded prediction, which for
mutually exclusive siblings selects at most one child), else stop. ``threshold=0`` descends to
a leaf. Ties go to the first class in hierarchy order.

After ``fit`` the trees are flat arrays (as :mod:`classifiers.trees`): leaves point to
themselves (both ways), so ``depth`` steps from the roots land every tree on its leaf; one row is walked for
all trees at once in numpy.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np
from sklearn.utils.validation import check_is_fitted, validate_data

from classifiers.base import GuardClassifier, check_shape
from classifiers.errors import ClassifierInputError, ModelFormatError

SEP = "/"


class Hierarchy:
    """A class hierarchy: its nodes as paths ``a/b/c``, parents before children.

    ``Hierarchy(["none", "x/x+/1", ...])`` adds every ancestor of every path given.
    """

    def __init__(self, paths: Iterable[str]) -> None:
        order: dict[str, None] = {}
        for p in paths:
            if not isinstance(p, str) or not p or any(not part for part in p.split(SEP)):
                raise ValueError(f"class path {p!r} is not 'a/b/c' with non-empty parts")
            parts = p.split(SEP)
            for d in range(1, len(parts) + 1):
                order.setdefault(SEP.join(parts[:d]))
        nodes = sorted(order, key=lambda n: n.count(SEP))  # stable: keeps first-seen order per level
        if len(nodes) < 2:
            raise ValueError("a hierarchy needs at least 2 classes")
        self.nodes: tuple[str, ...] = tuple(nodes)
        self.index: dict[str, int] = {n: i for i, n in enumerate(nodes)}
        self.depth = np.array([n.count(SEP) + 1 for n in nodes], dtype=np.intp)
        self.parent = np.array(
            [self.index[n.rsplit(SEP, 1)[0]] if SEP in n else -1 for n in nodes], dtype=np.intp
        )
        self.names: tuple[str, ...] = tuple(n.rsplit(SEP, 1)[-1] for n in nodes)
        self.max_depth = int(self.depth.max())
        self.children: list[list[int]] = [[] for _ in nodes]
        self.top: list[int] = []
        for i, p in enumerate(self.parent):
            (self.top if p < 0 else self.children[p]).append(i)
        #: local names found at each level (1-based: ``level_names[1]``)
        self.level_names: dict[int, set[str]] = {
            d: {self.names[i] for i in range(len(nodes)) if self.depth[i] == d} for d in range(1, self.max_depth + 1)
        }

    @classmethod
    def from_tree(cls, tree: Mapping[str, Any]) -> Hierarchy:
        """From nested data: ``{"none": {}, "x": {"x+": ["1", "2"], "x-": [...]}}`` (a mapping,
        a list of names, or empty at each level)."""
        out: list[str] = []

        def walk(node: Any, prefix: str) -> None:
            if isinstance(node, Mapping):
                items: Iterable[tuple[Any, Any]] = node.items()
            elif isinstance(node, list | tuple):
                items = ((n, None) for n in node)
            elif node is None:
                return
            else:
                raise ValueError(f"hierarchy under {prefix or 'the root'!r} must be a mapping or a list")
            for name, sub in items:
                path = f"{prefix}{SEP}{name}" if prefix else str(name)
                out.append(path)
                walk(sub, path)

        walk(tree, "")
        return cls(out)

    def __len__(self) -> int:
        return len(self.nodes)

    def ancestors(self, i: int) -> list[int]:
        """Node ``i`` and its ancestors, deepest first."""
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parent[i])
        return out

    def label_matrix(self, paths: Sequence[str]) -> np.ndarray:
        """The binary label vectors (eq. 11) of ``paths``: shape ``(n, len(self))``."""
        Y = np.zeros((len(paths), len(self.nodes)))
        for r, p in enumerate(paths):
            i = self.index.get(p)
            if i is None:
                raise ValueError(f"label {p!r} is not a class of the hierarchy")
            Y[r, self.ancestors(i)] = 1.0
        return Y

    def weights(self, w0: float) -> np.ndarray:
        """``w(c) = w0^depth(c)`` of eq. 14."""
        return float(w0) ** self.depth.astype(np.float64)

    def descend(self, p: Sequence[float], threshold: float) -> list[int]:
        """The label path of per-class probabilities ``p`` under the module's rule: node indices
        from level 1 down."""
        best = max(self.top, key=lambda i: p[i])
        path = [best]
        while self.children[best]:
            child = max(self.children[best], key=lambda i: p[i])
            if p[child] < threshold or p[child] <= 0.0:
                break
            path.append(child)
            best = child
        return path


def pih_hierarchy(max_mm: int = 10) -> Hierarchy:
    """Seed 000's peg-in-hole classes: ``none`` / ``x``, ``y`` -> ``x+``, ``x-``, ``y+``, ``y-``
    -> the magnitude ``1`` .. ``max_mm`` (mm)."""
    mags = [str(m) for m in range(1, max_mm + 1)]
    return Hierarchy.from_tree({"none": None, **{a: {f"{a}{s}": mags for s in "+-"} for a in "xy"}})


def ring_hierarchy(max_mm: int = 10) -> Hierarchy:
    """Seed 000's copper-ring classes: those of :func:`pih_hierarchy` plus ``bad_part``."""
    return Hierarchy(["none", "bad_part", *pih_hierarchy(max_mm).nodes[1:]])


class Levels:
    """A path's values per level, 1-based: ``levels[1]`` in nets, ``levels(1)`` in Python.

    A level the hierarchy has but the path does not reach gives ``None``; a level outside
    ``1..max_depth`` raises ``IndexError``.
    """

    __slots__ = ("_max", "_values")

    def __init__(self, values: Sequence[Any], max_depth: int) -> None:
        self._values = tuple(values)
        self._max = max_depth

    def __getitem__(self, k: int) -> Any:
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= self._max:
            raise IndexError(f"level {k!r} is not one of 1..{self._max}")
        return self._values[k - 1] if k <= len(self._values) else None

    __call__ = __getitem__

    def __len__(self) -> int:
        return len(self._values)

    def __iter__(self) -> Iterator[Any]:
        return iter(self._values)

    def __repr__(self) -> str:
        return f"Levels{self._values!r}"


class HierarchicalContext:
    """What ``context('pct')`` gives a net: the label path with its probabilities.

    ``path`` (``'x/x-/6'``), ``level[k]`` (``'x-'`` for k=2; ``None`` past the path's end),
    ``prob[k]`` (probability of the path's class at level k), ``depth``, ``confidence`` (of the
    deepest class), ``proba`` (every class path -> probability).
    """

    __slots__ = ("_h", "_p", "confidence", "depth", "level", "path", "prob")

    def __init__(self, hierarchy: Hierarchy, p: list[float], nodes: list[int]) -> None:
        self._h, self._p = hierarchy, p
        self.path: str = hierarchy.nodes[nodes[-1]]
        self.depth: int = len(nodes)
        self.level = Levels([hierarchy.names[i] for i in nodes], hierarchy.max_depth)
        self.prob = Levels([p[i] for i in nodes], hierarchy.max_depth)
        self.confidence: float = p[nodes[-1]]

    @property
    def proba(self) -> dict[str, float]:
        """Probability of every class of the hierarchy, by path."""
        return dict(zip(self._h.nodes, self._p, strict=True))

    def __repr__(self) -> str:
        return f"HierarchicalContext(path={self.path!r}, confidence={self.confidence:.3f})"


def _n_subspace(max_features: str | int | float | None, n_features: int) -> int:
    if max_features is None:
        return n_features
    if max_features == "sqrt+1":
        return min(n_features, math.isqrt(n_features) + 1)
    if max_features == "sqrt":
        return max(1, math.isqrt(n_features))
    if isinstance(max_features, bool):
        raise ValueError("max_features must be 'sqrt+1', 'sqrt', an int, a fraction or None")
    if isinstance(max_features, int):
        if max_features < 1:
            raise ValueError("max_features must be at least 1")
        return min(n_features, max_features)
    if isinstance(max_features, float) and 0.0 < max_features <= 1.0:
        return max(1, int(max_features * n_features))
    raise ValueError(f"max_features {max_features!r}: expected 'sqrt+1', 'sqrt', an int, a fraction or None")


def grow_tree(
    X: np.ndarray, Y: np.ndarray, w: np.ndarray, rows: np.ndarray, k: int, min_leaf: int,
    max_depth: int | None, rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """One PCT on ``X[rows]``, label vectors ``Y[rows]``, class weights ``w``: node arrays
    ``feature, threshold, left, right, value`` (leaves point to themselves) and ``depth``."""
    feature: list[int] = []
    threshold: list[float] = []
    left: list[int] = []
    right: list[int] = []
    value: list[np.ndarray] = []
    deepest = 0
    n_features = X.shape[1]
    sqrt_w = np.sqrt(w)
    Yw = Y * sqrt_w  # label vectors scaled by sqrt(w): squared norms are weighted distances
    cols = np.arange(n_features)
    counts = np.arange(1, rows.size + 1, dtype=np.float64)[:, None]
    stack: list[tuple[np.ndarray, int, int, bool]] = [(rows, 0, -1, False)]
    while stack:
        idx, d, parent, is_right = stack.pop()
        node = len(feature)
        if parent >= 0:
            (right if is_right else left)[parent] = node
        deepest = max(deepest, d)
        n = idx.size
        # the prototype from the 0/1 labels themselves: exact counts keep child <= parent
        value.append(Y[idx].sum(axis=0) / n)
        Yn = Yw[idx]
        S = Yn.sum(axis=0)
        feature.append(0)
        threshold.append(0.0)  # a leaf points to itself both ways: any finite threshold does
        left.append(node)
        right.append(node)
        if n < 2 * min_leaf or (max_depth is not None and d >= max_depth):
            continue
        ss = float(S @ S)
        base = ss / n
        if float(S @ sqrt_w) - base <= 1e-12:  # |E| Var(E) = sum_i w_i (n_i - n_i^2/|E|) = 0: pure
            continue
        fs = rng.choice(n_features, size=k, replace=False) if k < n_features else np.arange(n_features)
        Xn = X[idx[:, None], fs]  # (n, k)
        order = np.argsort(Xn, axis=0, kind="stable")
        xs = Xn[order, cols[:k]]
        C = np.cumsum(Yn[order[:-1]], axis=0)  # (n-1, k, L): weighted class counts left of each cut
        nl = counts[: n - 1]
        nr = n - nl
        # maximise |C|^2/n_l + |S - C|^2/n_r (it minimises the children's summed variance),
        # expanded so that the (n, k, L) tensor is read twice: |C|^2 and C.S
        q = np.einsum("ijl,ijl->ij", C, C) * (1 / nl + 1 / nr) + (ss - 2 * (C @ S)) / nr
        valid = xs[1:] > xs[:-1]
        valid[: min_leaf - 1] = False
        valid[n - min_leaf:] = False
        q = np.where(valid, q, -np.inf)
        best = int(np.argmax(q))
        i, j = divmod(best, k)
        if not q[i, j] - base > 1e-12:
            continue
        lo, hi = float(xs[i, j]), float(xs[i + 1, j])
        t = (lo + hi) / 2
        if t >= hi:  # adjacent floats: the midpoint rounds up
            t = lo
        feature[node] = int(fs[j])
        threshold[node] = t
        stack.append((idx[order[i + 1:, j]], d + 1, node, True))
        stack.append((idx[order[: i + 1, j]], d + 1, node, False))
    return {
        "feature": np.asarray(feature, dtype=np.intp),
        "threshold": np.asarray(threshold, dtype=np.float64),
        "left": np.asarray(left, dtype=np.intp),
        "right": np.asarray(right, dtype=np.intp),
        "value": np.asarray(value, dtype=np.float64),
        "depth": np.asarray(deepest, dtype=np.intp),
    }


class PCTClassifier(GuardClassifier):
    """Random forest of predictive clustering trees for hierarchical multi-label classification.

    Labels ``y`` are class paths (``'none'``, ``'x/x-/6'``); ``hierarchy`` (paths, ancestors
    implied) fixes the classes, else they are those of ``y``. ``classes_`` (and ``labels``) are
    all class paths, parents first; ``predict_proba`` gives one probability per class (not
    summing to 1: an example is in a class and its ancestors); ``predict`` the label path
    (module doc). Defaults are seed 000's CLUS settings: 50 trees, ``w0 = 0.75``,
    ``floor(sqrt(n_features)) + 1`` features per node, bootstrap samples; ``min_samples_leaf=2``
    is CLUS's default minimal leaf weight.
    """

    kind = "pct"

    def __init__(
        self,
        n_estimators: int = 50,
        w0: float = 0.75,
        max_features: str | int | float | None = "sqrt+1",
        min_samples_leaf: int = 2,
        max_depth: int | None = None,
        bootstrap: bool = True,
        threshold: float = 0.5,
        hierarchy: Sequence[str] | None = None,
        random_state: int = 0,
        features: Sequence[str] | None = None,
    ) -> None:
        self.n_estimators = n_estimators
        self.w0 = w0
        self.max_features = max_features
        self.min_samples_leaf = min_samples_leaf
        self.max_depth = max_depth
        self.bootstrap = bootstrap
        self.threshold = threshold
        self.hierarchy = hierarchy
        self.random_state = random_state
        self.features = features

    # -- training ---------------------------------------------------------------------------

    def fit(self, X: Any, y: Any, **fit_params: Any) -> PCTClassifier:
        """Fit on ``X`` (n_samples, n_features) and class paths ``y``; returns ``self``."""
        if fit_params:
            raise TypeError(f"unexpected fit parameters {sorted(fit_params)}")
        X = validate_data(self, X, dtype=np.float64)
        paths = [str(v) for v in np.asarray(y, dtype=object).ravel()]
        if len(paths) != X.shape[0]:
            raise ValueError(f"X has {X.shape[0]} rows but y has {len(paths)} labels")
        if self.n_estimators < 1 or self.min_samples_leaf < 1 or not 0.0 < self.w0 <= 1.0:
            raise ValueError("n_estimators and min_samples_leaf must be >= 1, w0 in (0, 1]")
        if not 0.0 <= self.threshold <= 1.0:
            raise ValueError("threshold must be in [0, 1]")
        hierarchy = Hierarchy(self.hierarchy if self.hierarchy is not None else paths)
        Y = hierarchy.label_matrix(paths)  # ValueError names a label outside the hierarchy
        self.classes_ = np.asarray(hierarchy.nodes)
        self.input_spec_ = self._spec_for(X.shape[1])
        w = hierarchy.weights(self.w0)
        k = _n_subspace(self.max_features, X.shape[1])
        rng = np.random.default_rng(self.random_state)
        n = X.shape[0]
        trees = []
        for _ in range(self.n_estimators):
            rows = rng.integers(0, n, size=n) if self.bootstrap else np.arange(n)
            trees.append(grow_tree(X, Y, w, rows, k, self.min_samples_leaf, self.max_depth, rng))
        self._set_weights(_concat(trees))
        self._bind()
        return self

    def _fit(self, X: np.ndarray, y: np.ndarray, **fit_params: Any) -> None:  # pragma: no cover
        raise NotImplementedError("PCTClassifier.fit trains on class paths directly")

    # -- inference --------------------------------------------------------------------------

    def _walk(self, X: np.ndarray) -> np.ndarray:
        node = np.broadcast_to(self._roots, (X.shape[0], self._n_trees)).copy()
        rows = np.arange(X.shape[0])[:, None]
        for _ in range(self._depth):
            go_left = X[rows, self._feature[node]] <= self._threshold[node]
            node = np.where(go_left, self._left[node], self._right[node])
        return node

    def _proba(self, X: np.ndarray) -> np.ndarray:
        p = self._value[self._walk(X)].mean(axis=1)
        for i in self._nonroot:  # parents first: a no-op by construction (module doc)
            np.minimum(p[:, i], p[:, self._h.parent[i]], out=p[:, i])
        return p

    def _proba_one(self, row: np.ndarray) -> np.ndarray:
        # one row: a plain walk per tree stops at its own leaf (the batch walk always takes the
        # deepest tree's steps), ~1.5x faster than the vectorised walk at depth ~25
        r = row.tolist()
        feature, threshold, left, right = self._lists
        leaves = self._leaf_buffer
        for t, node in enumerate(self._root_list):
            nxt = left[node]
            while nxt != node:
                node = nxt if r[feature[node]] <= threshold[node] else right[node]
                nxt = left[node]
            leaves[t] = node
        return self._value[leaves].mean(axis=0)

    def _best_one(self, row: np.ndarray) -> tuple[int, float]:
        p = self._proba_one(row).tolist()
        path = self._h.descend(p, self.threshold)
        return path[-1], p[path[-1]]

    def predict(self, X: Any, threshold: float | None = None) -> np.ndarray:
        """The label path of each row (module doc's rule; ``threshold`` defaults to the model's)."""
        t = self.threshold if threshold is None else threshold
        proba = self.predict_proba(X)
        return np.asarray([self._h.nodes[self._h.descend(p, t)[-1]] for p in proba.tolist()])

    def context_one(self, x: Any) -> HierarchicalContext:
        """One sample's label path with its probabilities (what ``context(...)`` returns);
        checks shape and finiteness like :meth:`predict_one`."""
        check_is_fitted(self)
        try:
            row = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ClassifierInputError(f"sample is not a numeric vector: {exc}") from None
        if row.shape != self._row_shape:
            raise ClassifierInputError(f"sample has shape {row.shape}, pct expects {self._row_shape}")
        if not np.isfinite(row).all():
            raise ClassifierInputError("sample contains NaN or infinity")
        p = self._proba_one(row).tolist()
        return HierarchicalContext(self._h, p, self._h.descend(p, self.threshold))

    @property
    def class_hierarchy(self) -> Hierarchy:
        """The fitted class hierarchy."""
        check_is_fitted(self)
        return self._h

    # -- storage ----------------------------------------------------------------------------

    def _weights(self) -> dict[str, np.ndarray]:
        return {k: v.astype(np.int64) if v.dtype == np.intp else v for k, v in self.tree_arrays_.items()}

    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        n = check_shape(arrays, "feature", (None,)).shape[0]
        L = len(self.classes_)
        a = {
            "feature": arrays["feature"].astype(np.intp),
            "threshold": check_shape(arrays, "threshold", (n,)).astype(np.float64),
            "left": check_shape(arrays, "left", (n,)).astype(np.intp),
            "right": check_shape(arrays, "right", (n,)).astype(np.intp),
            "value": check_shape(arrays, "value", (n, L)).astype(np.float64),
            "roots": check_shape(arrays, "roots", (None,)).astype(np.intp),
            "depth": check_shape(arrays, "depth", (1,)).astype(np.intp),
        }
        if n == 0 or a["roots"].size == 0:
            raise ModelFormatError("weights hold no tree")
        for name, hi in (("left", n), ("right", n), ("roots", n), ("feature", self.n_features_in_)):
            if a[name].min() < 0 or a[name].max() >= hi:
                raise ModelFormatError(f"weights array {name!r} has indices outside 0..{hi - 1}")
        if not 0 <= a["depth"][0] <= n:
            raise ModelFormatError("weights array 'depth' is out of range")
        if not (np.isfinite(a["value"]).all() and (a["value"] >= 0).all() and (a["value"] <= 1).all()):
            raise ModelFormatError("weights array 'value' must hold probabilities in [0, 1]")
        self.tree_arrays_ = a
        self._feature, self._threshold = a["feature"], a["threshold"]
        self._left, self._right, self._value = a["left"], a["right"], a["value"]
        self._roots, self._depth = a["roots"], int(a["depth"][0])
        self._n_trees = a["roots"].size
        self._lists = (a["feature"].tolist(), a["threshold"].tolist(), a["left"].tolist(), a["right"].tolist())
        self._root_list = a["roots"].tolist()
        self._leaf_buffer = np.empty(self._n_trees, dtype=np.intp)

    def _bind(self) -> None:
        try:
            self._h = Hierarchy(str(c) for c in self.classes_)
        except ValueError as exc:
            raise ModelFormatError(f"labels are not a class hierarchy: {exc}") from None
        if self._h.nodes != tuple(str(c) for c in self.classes_):
            raise ModelFormatError("labels must list every class path, parents before children")
        self._nonroot = [i for i in range(len(self._h)) if self._h.parent[i] >= 0]
        super()._bind()


def _concat(trees: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Flatten trees into one set of node arrays with global indices."""
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("feature", "threshold", "left", "right", "value")}
    roots, offset = [], 0
    for t in trees:
        out["feature"].append(t["feature"])
        out["threshold"].append(t["threshold"])
        out["left"].append(t["left"] + offset)
        out["right"].append(t["right"] + offset)
        out["value"].append(t["value"])
        roots.append(offset)
        offset += t["feature"].size
    arrays = {k: np.concatenate(v) for k, v in out.items()}
    arrays["roots"] = np.asarray(roots, dtype=np.intp)
    arrays["depth"] = np.asarray([max(int(t["depth"]) for t in trees)], dtype=np.intp)
    return arrays
