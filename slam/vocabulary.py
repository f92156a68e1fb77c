"""DBoW2 ORB vocabularies: build one by hierarchical k-medians, write and read DBoW2's text format.

ORB-SLAM loads its bag-of-words vocabulary with DBoW2's ``loadFromTextFile``. The text format:

- a header line ``k L scoring weighting`` (branching factor, depth, scoring 0 = L1 norm, weighting 0 = TF-IDF);
- one line per tree node except the root, in node-id order (node ids 1, 2, ...; the root is node 0):
  ``parent isLeaf d0 .. d31 weight``: the parent's node id, 1 for a leaf (a word), the 32 bytes of the node's
  ORB descriptor as integers 0..255 and the node's weight (the word's idf at leaves, 0 inside the tree).

ORB-SLAM descends the tree by Hamming distance (nearest child at each level) to find a descriptor's word; a
word of weight 0 is a stop word that ORB-SLAM ignores (``SearchByBoW`` never sees its features), so every
leaf weight written here is > 0.

Building follows DBoW2's definition: at each node the node's descriptors are split into ``k`` clusters by
k-medians in Hamming space (k-means++ seeding, assignment to the nearest centre, each centre the bitwise
majority of its members, until assignments are stable), recursively to depth ``L``; a cluster with at most
``k`` distinct descriptors gets one child per descriptor, and every leaf lies at depth ``L`` (short branches
are continued by single children, as DBoW2 does), so ORB-SLAM's direct-index level ``L - 4`` exists on every
path. Leaf weights are the smoothed inverse document frequency ``ln(1 + N / n_i)`` over the ``N`` training
images (``n_i``: images with a descriptor in word i, at least 1), which is > 0 even for a word seen in every
image; DBoW2's plain ``ln(N / n_i)`` would make such words stop words.

The standard ``ORBvoc.txt`` (139 MB) is never downloaded: :func:`resolve_vocabulary` takes a user's file by
path (config ``slam.vocabulary`` or the environment variable ``PYORBSLAM3_VOCAB``), and
:func:`default_vocabulary` builds the project's own vocabulary once and caches it.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence

import cv2
import numpy as np

from pipeline.errors import DataError
from pipeline.fsutil import atomic_path

PathLike = os.PathLike | str

DESCRIPTOR_BYTES = 32
"""ORB descriptors are 256 bits = 32 bytes."""

SCORING_L1 = 0
WEIGHTING_TF_IDF = 0

VOCAB_ENV = "PYORBSLAM3_VOCAB"
"""Environment variable naming a user's vocabulary file (the same one pyorbslam3 reads)."""

_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], dtype=np.uint8)


ORBSLAM_LEVELS_UP = 4
"""ORB-SLAM's ``Frame::ComputeBoW`` / ``KeyFrame::ComputeBoW`` build the feature vector 4 levels above the words."""

DEFAULT_K, DEFAULT_LEVELS = 10, ORBSLAM_LEVELS_UP + 2
"""Branching factor and depth of the vocabularies built here: ORBvoc.txt's (k 10, L 6: 100 BoW groups)."""


# ----------------------------------------------------------------------------------------- data type
@dataclass(frozen=True)
class Vocabulary:
    """A DBoW2 vocabulary tree over ORB descriptors.

    Attributes:
        k: branching factor (children per node, at most).
        levels: depth L of the tree (the root is level 0, the words are at level L).
        parents: (N,) int64 parent node id of each node; node 0 is the root (parent -1).
        is_leaf: (N,) bool, True for words.
        descriptors: (N, 32) uint8 node descriptors (the root's is all zeros).
        weights: (N,) float64 node weights (idf at leaves, 0 inside the tree).
        scoring: DBoW2 scoring type (0 = L1 norm, ORB-SLAM's).
        weighting: DBoW2 weighting type (0 = TF-IDF, ORB-SLAM's).
    """

    k: int
    levels: int
    parents: np.ndarray
    is_leaf: np.ndarray
    descriptors: np.ndarray
    weights: np.ndarray
    scoring: int = SCORING_L1
    weighting: int = WEIGHTING_TF_IDF

    def __post_init__(self) -> None:
        n = self.parents.shape[0]
        # a caller's contract (read_vocabulary checks a file before building one): ValueError / TypeError
        if self.descriptors.dtype != np.uint8:
            raise TypeError(f"vocabulary descriptors must be uint8, got {self.descriptors.dtype}")
        if self.descriptors.shape != (n, DESCRIPTOR_BYTES):
            raise ValueError(f"vocabulary descriptors must be ({n}, {DESCRIPTOR_BYTES}), got {self.descriptors.shape}")
        if self.is_leaf.shape != (n,) or self.weights.shape != (n,):
            raise ValueError(f"vocabulary is_leaf / weights must be ({n},), got {self.is_leaf.shape} / "
                             f"{self.weights.shape}")
        if n == 0 or self.parents[0] != -1:
            raise ValueError("vocabulary node 0 must be the root (parent -1)")

    @property
    def n_nodes(self) -> int:
        """Number of nodes including the root."""
        return int(self.parents.shape[0])

    @property
    def n_words(self) -> int:
        return int(self.is_leaf.sum())

    @property
    def word_nodes(self) -> np.ndarray:
        """(W,) node ids of the words, in word-id order (DBoW2 numbers words in node-id order)."""
        return np.flatnonzero(self.is_leaf)

    def node_levels(self) -> np.ndarray:
        """(N,) int64 depth of every node (root 0; parents come before their children in node order)."""
        lv = np.zeros(self.n_nodes, np.int64)
        for i in range(1, self.n_nodes):
            lv[i] = lv[self.parents[i]] + 1
        return lv

    def bow_index_nodes(self, levels_up: int = ORBSLAM_LEVELS_UP) -> int:
        """How many groups ORB-SLAM's BoW matching sorts a frame's features into: the nodes ``levels_up`` levels
        above the words (its ``ComputeBoW`` uses 4), the root alone when the tree is not deeper than that.
        Monocular tracking needs many (its map points are triangulated from BoW matches): ORBvoc.txt (k 10,
        L 6) has 100; a tree with L <= 4 has 1 and ORB-SLAM loses a monocular map within frames."""
        level = max(self.levels - levels_up, 0)
        return int((self.node_levels() == level).sum())

    def children(self) -> list[np.ndarray]:
        """Children node ids of every node, in node-id order."""
        order = np.argsort(self.parents[1:], kind="stable") + 1
        counts = np.bincount(self.parents[1:], minlength=self.n_nodes)
        starts = np.concatenate([[0], np.cumsum(counts)])
        return [order[starts[i]:starts[i + 1]] for i in range(self.n_nodes)]

    def transform(self, descriptors: np.ndarray) -> np.ndarray:
        """Word id (0..W-1) of each descriptor, descending the tree as DBoW2 does.

        At each node the child with the smallest Hamming distance wins (the first child on ties), until a
        node without children is reached.

        Args:
            descriptors: (M, 32) uint8 ORB descriptors.

        Returns:
            (M,) int64 word ids.
        """
        descriptors = _check_descriptors(descriptors)
        children = self.children()
        node = np.zeros(descriptors.shape[0], dtype=np.int64)
        active = np.ones(descriptors.shape[0], dtype=bool)
        bits = _unpack(descriptors)
        while active.any():
            for parent in np.unique(node[active]):
                members = np.flatnonzero(active & (node == parent))
                ch = children[parent]
                if ch.size == 0:
                    active[members] = False
                    continue
                d = hamming_bits(bits[members], _unpack(self.descriptors[ch]))
                node[members] = ch[np.argmin(d, axis=1)]
        word_of_node = np.full(self.n_nodes, -1, dtype=np.int64)
        word_of_node[self.word_nodes] = np.arange(self.n_words)
        words = word_of_node[node]
        if (words < 0).any():
            raise ValueError("vocabulary tree has an inner node without children")
        return words


# ----------------------------------------------------------------------------------------- Hamming maths
def _check_descriptors(descriptors: np.ndarray) -> np.ndarray:
    d = np.asarray(descriptors)
    if d.dtype != np.uint8:
        raise TypeError(f"ORB descriptors must be uint8, got {d.dtype}")
    if d.ndim != 2 or d.shape[1] != DESCRIPTOR_BYTES:
        raise ValueError(f"ORB descriptors must be (M, {DESCRIPTOR_BYTES}), got {d.shape}")
    return d


def _unpack(descriptors: np.ndarray) -> np.ndarray:
    """(M, 32) uint8 -> (M, 256) float32 bits."""
    return np.unpackbits(descriptors, axis=1).astype(np.float32)


def hamming_bits(a_bits: np.ndarray, b_bits: np.ndarray) -> np.ndarray:
    """Hamming distances between two sets of unpacked descriptors ((M, 256) and (K, 256) 0/1) -> (M, K)."""
    dot = a_bits @ b_bits.T
    d = a_bits.sum(1)[:, None] + b_bits.sum(1)[None, :] - 2.0 * dot
    return np.rint(d).astype(np.int32)


def hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamming distances (bits) between (M, 32) and (K, 32) uint8 descriptors -> (M, K) int32."""
    a, b = _check_descriptors(a), _check_descriptors(b)
    return hamming_bits(_unpack(a), _unpack(b))


def popcount(descriptors: np.ndarray) -> np.ndarray:
    """Number of set bits of each (M, 32) uint8 descriptor -> (M,) int."""
    return _POPCOUNT[_check_descriptors(descriptors)].sum(axis=1, dtype=np.int64)


def bitwise_majority(descriptors: np.ndarray) -> np.ndarray:
    """The Hamming-space median of a set of binary descriptors: each bit set iff set in at least half.

    Args:
        descriptors: (M, 32) uint8, M >= 1.

    Returns:
        (32,) uint8.
    """
    d = _check_descriptors(descriptors)
    if d.shape[0] == 0:
        raise ValueError("the bitwise majority of an empty set is undefined")
    counts = np.unpackbits(d, axis=1).sum(axis=0, dtype=np.int64)
    return np.packbits(2 * counts >= d.shape[0])


# ----------------------------------------------------------------------------------------- k-medians
def kmedians(descriptors: np.ndarray, k: int, rng: np.random.Generator,
             max_iters: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """Cluster binary descriptors into at most ``k`` clusters by k-medians in Hamming space.

    k-means++ seeding (each new seed drawn with probability proportional to the squared Hamming distance
    to the nearest seed), then alternate assignment to the nearest centre and bitwise-majority centres
    until the assignment no longer changes (or ``max_iters``). Clusters left empty are dropped.

    Args:
        descriptors: (M, 32) uint8 with at least ``k`` distinct rows.
        k: number of clusters, >= 2.
        rng: random generator (the only source of randomness).

    Returns:
        centres (C, 32) uint8 with C <= k, labels (M,) int64 in 0..C-1.
    """
    d = _check_descriptors(descriptors)
    m = d.shape[0]
    if k < 2:
        raise ValueError(f"k-medians needs k >= 2, got {k}")
    bits = _unpack(d)
    seeds = [int(rng.integers(m))]
    nearest = hamming_bits(bits, bits[seeds]).min(axis=1).astype(np.float64)
    while len(seeds) < k:
        p = nearest ** 2
        total = p.sum()
        if total <= 0:
            break  # fewer than k distinct descriptors
        nxt = int(rng.choice(m, p=p / total))
        seeds.append(nxt)
        nearest = np.minimum(nearest, hamming_bits(bits, bits[[nxt]])[:, 0])
    centres_bits = bits[seeds]
    labels = np.full(m, -1, dtype=np.int64)
    for _ in range(max_iters):
        new = np.argmin(hamming_bits(bits, centres_bits), axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
        onehot = np.zeros((centres_bits.shape[0], m), dtype=np.float32)
        onehot[labels, np.arange(m)] = 1.0
        sizes = onehot.sum(axis=1)
        keep = sizes > 0
        counts = onehot[keep] @ bits
        centres_bits = (2.0 * counts >= sizes[keep, None]).astype(np.float32)
        if not keep.all():
            remap = np.cumsum(keep) - 1
            labels = remap[labels]
    centres = np.packbits(centres_bits.astype(np.uint8), axis=1)
    return centres, labels


# ----------------------------------------------------------------------------------------- building
def build_vocabulary(descriptors_per_image: Sequence[np.ndarray], k: int = DEFAULT_K, levels: int = DEFAULT_LEVELS,
                     seed: int = 0, progress: Optional[Callable[[int], None]] = None) -> Vocabulary:
    """Build a DBoW2 vocabulary from the ORB descriptors of a set of training images.

    Args:
        descriptors_per_image: one (M_i, 32) uint8 array per image (the images are the idf documents).
        k: branching factor, 2..20 (DBoW2's loader accepts no more).
        levels: depth L, 1..10.
        seed: seed of the k-means++ seeding.
        progress: called with the number of descriptors of each node split (at most ``levels`` x all).

    Returns:
        The vocabulary, every leaf at depth ``levels`` with weight > 0.
    """
    if not 2 <= k <= 20:
        raise ValueError(f"vocabulary branching factor k must be in 2..20, got {k}")
    if not 1 <= levels <= 10:
        raise ValueError(f"vocabulary depth L must be in 1..10, got {levels}")
    per_image = [_check_descriptors(d) for d in descriptors_per_image]
    if not per_image or sum(d.shape[0] for d in per_image) == 0:
        raise DataError("no ORB descriptors to build a vocabulary from")
    all_desc = np.concatenate(per_image, axis=0)
    if np.unique(all_desc, axis=0).shape[0] < k:
        raise DataError(f"only {np.unique(all_desc, axis=0).shape[0]} distinct descriptors, fewer than k = {k}")
    rng = np.random.default_rng(seed)

    parents: list[int] = [-1]
    descs: list[np.ndarray] = [np.zeros(DESCRIPTOR_BYTES, dtype=np.uint8)]
    leaf: list[bool] = [False]

    def add(parent: int, desc: np.ndarray, is_leaf: bool) -> int:
        parents.append(parent)
        descs.append(desc)
        leaf.append(is_leaf)
        return len(parents) - 1

    def chain_to_leaf(parent: int, desc: np.ndarray, level: int) -> None:
        # DBoW2 keeps every word at depth L: continue a short branch by single children.
        node = parent
        for lv in range(level, levels + 1):
            node = add(node, desc, lv == levels)

    # Breadth-first: node ids grow level by level, children of one node are consecutive.
    queue: list[tuple[int, np.ndarray, int]] = [(0, all_desc, 1)]
    while queue:
        nxt: list[tuple[int, np.ndarray, int]] = []
        for parent, members, level in queue:
            distinct = np.unique(members, axis=0)
            if distinct.shape[0] <= k:
                clusters = [(row, members[np.all(members == row, axis=1)]) for row in distinct]
            else:
                centres, labels = kmedians(members, k, rng)
                clusters = [(centres[c], members[labels == c]) for c in range(centres.shape[0])]
            for centre, sub in clusters:
                if level == levels:
                    add(parent, centre, True)
                elif np.unique(sub, axis=0).shape[0] == 1:
                    chain_to_leaf(parent, centre, level)
                else:
                    nxt.append((add(parent, centre, False), sub, level + 1))
            if progress is not None:
                progress(int(members.shape[0]))
        queue = nxt

    voc = Vocabulary(k=k, levels=levels, parents=np.array(parents, dtype=np.int64),
                     is_leaf=np.array(leaf, dtype=bool), descriptors=np.stack(descs).astype(np.uint8),
                     weights=np.zeros(len(parents), dtype=np.float64))
    return with_idf_weights(voc, per_image)


def with_idf_weights(voc: Vocabulary, descriptors_per_image: Sequence[np.ndarray]) -> Vocabulary:
    """Set leaf weights to the smoothed idf ``ln(1 + N / n_i)`` over the given images (inner nodes 0).

    ``N`` is the number of images, ``n_i`` the number of images with at least one descriptor whose word is
    i (taken as 1 for a word no training descriptor reaches).
    """
    n_docs = len(descriptors_per_image)
    if n_docs == 0:
        raise ValueError("idf weights need at least one training image")
    doc_freq = np.zeros(voc.n_words, dtype=np.int64)
    for d in descriptors_per_image:
        if d.shape[0]:
            doc_freq[np.unique(voc.transform(d))] += 1
    idf = np.log1p(n_docs / np.maximum(doc_freq, 1))
    weights = np.zeros(voc.n_nodes, dtype=np.float64)
    weights[voc.word_nodes] = idf
    return Vocabulary(k=voc.k, levels=voc.levels, parents=voc.parents, is_leaf=voc.is_leaf,
                      descriptors=voc.descriptors, weights=weights, scoring=voc.scoring, weighting=voc.weighting)


def orb_descriptors(image: np.ndarray, n_features: int = 2000) -> np.ndarray:
    """ORB descriptors of an image, with ORB-SLAM's extractor settings (8 levels, scale 1.2, FAST 20).

    Args:
        image: (H, W, 3) uint8 RGB or (H, W) uint8 grey.

    Returns:
        (M, 32) uint8 (M may be 0 for a blank image).
    """
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise TypeError(f"an image must be uint8, got {img.dtype}")
    if img.ndim not in (2, 3):
        raise ValueError(f"an image must be (H, W) or (H, W, 3), got shape {img.shape}")
    grey = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    orb = cv2.ORB_create(nfeatures=n_features, scaleFactor=1.2, nlevels=8, edgeThreshold=19,
                         patchSize=31, fastThreshold=20)
    _, desc = orb.detectAndCompute(grey, None)
    if desc is None:
        return np.zeros((0, DESCRIPTOR_BYTES), dtype=np.uint8)
    return np.ascontiguousarray(desc, dtype=np.uint8)


def build_vocabulary_from_images(images: Iterable[np.ndarray | PathLike], k: int = DEFAULT_K, levels: int = DEFAULT_LEVELS,
                                 n_features: int = 2000, seed: int = 0,
                                 progress: bool = False) -> Vocabulary:
    """Extract ORB descriptors from images (arrays or image files) and build a vocabulary from them."""
    from pipeline.kitti.files import read_image

    if not 2 <= k <= 20 or not 1 <= levels <= 10:  # the CLI's --k / --levels come here unchecked: DataError
        raise DataError(f"vocabulary needs k in 2..20 and L in 1..10, got k={k} L={levels}")
    items = list(images)
    if not items:
        raise DataError("no training images for the vocabulary")
    bar = _progress_bar(len(items), "ORB features", progress)
    per_image = []
    for item in items:
        img = item if isinstance(item, np.ndarray) else read_image(item)
        per_image.append(orb_descriptors(img, n_features))
        bar.update(1)
    bar.close()
    total = sum(d.shape[0] for d in per_image)
    bar = _progress_bar(total * levels, "k-medians", progress)
    voc = build_vocabulary(per_image, k=k, levels=levels, seed=seed, progress=bar.update)
    bar.close()
    return voc


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(total: int, desc: str, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="", leave=False)


# ----------------------------------------------------------------------------------------- text format
def format_vocabulary(voc: Vocabulary) -> str:
    """DBoW2 text of a vocabulary (header line, then one line per node from node 1 on).

    The text ends without a newline after the last node: DBoW2's loader reads lines until end of file and
    would turn a trailing empty line into an extra node.
    """
    lines = [f"{voc.k} {voc.levels} {voc.scoring} {voc.weighting}"]
    for i in range(1, voc.n_nodes):
        desc = " ".join(str(int(b)) for b in voc.descriptors[i])
        w = float(voc.weights[i])
        lines.append(f"{int(voc.parents[i])} {int(bool(voc.is_leaf[i]))} {desc} {w!r}")
    return "\n".join(lines)


def write_vocabulary(path: PathLike, voc: Vocabulary) -> Path:
    """Write a vocabulary in DBoW2's text format, atomically."""
    if (voc.weights[voc.word_nodes] <= 0).any():
        raise DataError("vocabulary has words of weight <= 0 (ORB-SLAM would ignore them)", path)
    with atomic_path(path) as tmp:
        tmp.write_text(format_vocabulary(voc))
    return Path(path)


def read_vocabulary(path: PathLike) -> Vocabulary:
    """Read a DBoW2 text vocabulary (as ORB-SLAM's ORBvoc.txt), checking what DBoW2's loader assumes."""
    path = Path(path)
    if not path.is_file():
        raise DataError("vocabulary file not found", path)
    with open(path) as f:
        header = f.readline().split()
        if len(header) != 4:
            raise DataError("vocabulary header must be 'k L scoring weighting'", path)
        try:
            k, levels, scoring, weighting = (int(v) for v in header)
        except ValueError:
            raise DataError("vocabulary header holds a value that is not an integer", path) from None
        if not (0 <= k <= 20 and 1 <= levels <= 10 and 0 <= scoring <= 5 and 0 <= weighting <= 3):
            raise DataError(f"vocabulary header out of DBoW2's range: k={k} L={levels} scoring={scoring} "
                            f"weighting={weighting}", path)
        rows = [line.split() for line in f if line.strip()]
    ncol = 3 + DESCRIPTOR_BYTES
    bad = [i for i, r in enumerate(rows) if len(r) != ncol]
    if bad:
        raise DataError(f"vocabulary node line {bad[0] + 2} has {len(rows[bad[0]])} fields, expected {ncol}", path)
    if not rows:
        raise DataError("vocabulary has no nodes", path)
    try:
        ints = np.array([r[:2 + DESCRIPTOR_BYTES] for r in rows], dtype=np.int64)
        weights = np.array([r[-1] for r in rows], dtype=np.float64)
    except ValueError:
        raise DataError("vocabulary node line holds a value that is not a number", path) from None
    parents = np.concatenate([[-1], ints[:, 0]])
    n = parents.shape[0]
    if ((parents[1:] < 0) | (parents[1:] >= np.arange(1, n))).any():
        raise DataError("vocabulary node has a parent id that does not precede it", path)
    if ((ints[:, 2:] < 0) | (ints[:, 2:] > 255)).any():
        raise DataError("vocabulary descriptor byte outside 0..255", path)
    is_leaf = np.concatenate([[False], ints[:, 1] > 0])
    has_children = np.zeros(n, dtype=bool)
    has_children[parents[1:]] = True
    if (is_leaf & has_children).any():
        raise DataError("vocabulary node marked as a leaf has children", path)
    if (~is_leaf[1:] & ~has_children[1:]).any():
        raise DataError("vocabulary inner node has no children", path)
    descriptors = np.zeros((n, DESCRIPTOR_BYTES), dtype=np.uint8)
    descriptors[1:] = ints[:, 2:].astype(np.uint8)
    return Vocabulary(k=k, levels=levels, parents=parents, is_leaf=is_leaf, descriptors=descriptors,
                      weights=np.concatenate([[0.0], weights]), scoring=scoring, weighting=weighting)


# ----------------------------------------------------------------------------------------- which file
def resolve_vocabulary(configured: Optional[PathLike] = None) -> Optional[Path]:
    """A user's vocabulary file: the configured path (``slam.vocabulary``), else ``$PYORBSLAM3_VOCAB``.

    Returns None when neither is set (the caller then uses :func:`default_vocabulary`). A path that is set
    but names no file raises :class:`DataError`. Nothing is ever downloaded.
    """
    if configured:
        p = Path(configured).expanduser()
        if not p.is_file():
            raise DataError("configured vocabulary (slam.vocabulary) not found", p)
        return p
    env = os.environ.get(VOCAB_ENV)
    if env:
        p = Path(env).expanduser()
        if not p.is_file():
            raise DataError(f"vocabulary named by ${VOCAB_ENV} not found", p)
        return p
    return None


def default_vocabulary(cache_dir: PathLike, images: Callable[[], Iterable[np.ndarray | PathLike]],
                       key: str = "default", k: int = DEFAULT_K, levels: int = DEFAULT_LEVELS, n_features: int = 2000, seed: int = 0,
                       progress: bool = False) -> Path:
    """The project's own vocabulary, built once from ``images()`` and cached in ``cache_dir``.

    Args:
        cache_dir: folder of the cached file ``orbvoc_<hash>.txt``.
        images: called only when the cache is missing; returns the training images (arrays or files).
        key: names the image source (e.g. ``synth-v1``); together with k, L, n_features and seed it forms
            the cache hash, so changing any of them builds a new file (the images themselves are not
            hashed, so that a cached vocabulary needs no image at all: change the key when they change).

    Returns:
        Path of the vocabulary file.
    """
    tag = hashlib.sha1(f"{key}|k={k}|L={levels}|n={n_features}|seed={seed}".encode()).hexdigest()[:12]
    path = Path(cache_dir) / f"orbvoc_k{k}_L{levels}_{tag}.txt"
    if path.is_file():
        return path
    voc = build_vocabulary_from_images(images(), k=k, levels=levels, n_features=n_features, seed=seed,
                                       progress=progress)
    return write_vocabulary(path, voc)
