"""DBoW2 vocabulary: Hamming maths, k-medians, tree structure, idf weights, text round trip, ORB-SLAM load."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.cli import main as cli_main
from pipeline.errors import DataError
from slam.orbslam import Mode, run_orbslam, sequence_frames
from slam.settings import settings_from_calib, write_settings
from slam.vocabulary import (
    bitwise_majority,
    build_vocabulary,
    build_vocabulary_from_images,
    default_vocabulary,
    format_vocabulary,
    hamming,
    kmedians,
    orb_descriptors,
    read_vocabulary,
    resolve_vocabulary,
    write_vocabulary,
)


def _desc(*bit_rows: str) -> np.ndarray:
    """Descriptors from bit strings (first 8 bits given, the other 248 zero)."""
    out = np.zeros((len(bit_rows), 32), dtype=np.uint8)
    for i, bits in enumerate(bit_rows):
        out[i, 0] = int(bits, 2)
    return out


def _noisy_clusters(rng, centres: np.ndarray, per: int, flips: int) -> tuple[np.ndarray, np.ndarray]:
    rows, labels = [], []
    for c, centre in enumerate(centres):
        bits = np.unpackbits(centre)
        for _ in range(per):
            b = bits.copy()
            idx = rng.choice(256, size=flips, replace=False)
            b[idx] ^= 1
            rows.append(np.packbits(b))
            labels.append(c)
    return np.stack(rows), np.array(labels)


def test_hamming_matches_xor_popcount(rng):
    a = rng.integers(0, 256, size=(7, 32), dtype=np.uint8)
    b = rng.integers(0, 256, size=(5, 32), dtype=np.uint8)
    want = np.array([[sum(bin(int(x) ^ int(y)).count("1") for x, y in zip(ra, rb)) for rb in b] for ra in a])
    np.testing.assert_array_equal(hamming(a, b), want)
    assert hamming(_desc("10110000"), _desc("01110001"))[0, 0] == 3


def test_contract_errors_are_value_and_type_errors():
    # arrays and arguments a caller got wrong: TypeError / ValueError, not the CLI's one-line DataError
    with pytest.raises(TypeError, match="uint8"):
        hamming(np.zeros((2, 32), np.int64), _desc("1"))
    with pytest.raises(ValueError, match=r"\(M, 32\)"):
        hamming(np.zeros((2, 16), np.uint8), _desc("1"))
    with pytest.raises(ValueError, match="empty"):
        bitwise_majority(np.zeros((0, 32), np.uint8))
    with pytest.raises(ValueError, match="k >= 2"):
        kmedians(_desc("1", "0"), 1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="branching factor"):
        build_vocabulary([_desc("1", "0")], k=1)
    with pytest.raises(TypeError, match="uint8"):
        orb_descriptors(np.zeros((8, 8), np.float32))
    # what the data or the CLI's --k / --levels give stays a DataError
    with pytest.raises(DataError, match="no ORB descriptors"):
        build_vocabulary([np.zeros((0, 32), np.uint8)], k=2)
    with pytest.raises(DataError, match="k in 2..20"):
        build_vocabulary_from_images([np.zeros((8, 8), np.uint8)], k=1)


def test_bitwise_majority_by_hand():
    # bits per column over 3 rows: 1,1,0 -> 1; 0,1,0 -> 0; 1,1,1 -> 1; 0,0,0 -> 0 ...
    d = _desc("10100000", "11100001", "00100001")
    assert bitwise_majority(d)[0] == int("10100001", 2)
    assert not bitwise_majority(d)[1:].any()
    # a tie (2 rows, one bit each) counts as set: the median of {0, 1} taken upward
    assert bitwise_majority(_desc("10000000", "00000000"))[0] == int("10000000", 2)


def test_kmedians_recovers_separated_clusters(rng):
    centres = rng.integers(0, 256, size=(3, 32), dtype=np.uint8)
    desc, truth = _noisy_clusters(rng, centres, per=40, flips=10)
    found, labels = kmedians(desc, 3, np.random.default_rng(1))
    assert found.shape == (3, 32)
    # each found cluster is exactly one true cluster
    for c in range(3):
        assert len(set(truth[labels == c])) == 1
    # the medians of 40 rows with 10 random flips each are the true centres
    assert sorted(map(bytes, found)) == sorted(map(bytes, centres))


def test_tree_structure_and_idf_by_hand(rng):
    centres = rng.integers(0, 256, size=(3, 32), dtype=np.uint8)
    a, _ = _noisy_clusters(rng, centres[:2], per=30, flips=6)   # image A: clusters 0 and 1
    b, _ = _noisy_clusters(rng, centres[1:], per=30, flips=6)   # image B: clusters 1 and 2
    voc = build_vocabulary([a, b], k=3, levels=2, seed=0)
    depth = voc.node_levels()
    assert depth[0] == 0 and (depth[1:][voc.parents[1:] == 0] == 1).all()
    assert (depth[voc.is_leaf] == 2).all()                       # every word at depth L
    assert np.bincount(voc.parents[1:], minlength=voc.n_nodes).max() <= 3
    assert (voc.weights[~voc.is_leaf] == 0).all()
    assert (voc.weights[voc.is_leaf] > 0).all()
    # top level: the three true clusters; the word of cluster 1 (in both images) has idf ln(1 + 2/2),
    # words only in one image ln(1 + 2/1)
    top = voc.children()[0]
    assert len(top) == 3
    words_a, words_b = set(voc.transform(a)), set(voc.transform(b))
    both = words_a & words_b
    w = voc.weights[voc.word_nodes]
    for word in range(voc.n_words):
        if word in both:
            assert w[word] == pytest.approx(math.log(2.0))
        elif word in words_a | words_b:
            assert w[word] == pytest.approx(math.log(3.0))
    assert both, "cluster 1 appears in both images"


def test_text_round_trip_and_format(tmp_path, small_vocab):
    voc = read_vocabulary(small_vocab)
    text = small_vocab.read_text()
    lines = text.split("\n")
    assert lines[0] == "4 3 0 0"
    assert not text.endswith("\n")  # DBoW2 would read a trailing empty line as one more node
    assert len(lines) - 1 == voc.n_nodes - 1 == 4 + 16 + 64
    assert all(len(line.split()) == 35 for line in lines[1:])
    assert voc.n_words == 64 and (voc.weights[voc.word_nodes] > 0).all()
    again = read_vocabulary(write_vocabulary(tmp_path / "again.txt", voc))
    for name in ("parents", "is_leaf", "descriptors", "weights"):
        np.testing.assert_array_equal(getattr(again, name), getattr(voc, name))
    assert format_vocabulary(again) == text


@pytest.mark.parametrize("text, match", [
    ("4 3 0\n0 1" + " 0" * 32 + " 0.5", "header"),
    ("30 3 0 0\n0 1" + " 0" * 32 + " 0.5", "range"),
    ("4 3 0 0\n0 1 1 2 3 0.5", "fields"),
    ("4 3 0 0\n5 1" + " 0" * 32 + " 0.5", "parent"),
    ("4 3 0 0\n0 0" + " 0" * 32 + " 0.0", "no children"),
])
def test_read_vocabulary_rejects_malformed(tmp_path, text, match):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(DataError, match=match):
        read_vocabulary(p)


def test_cli_builds_a_vocabulary(tmp_path, kitti_samples, capsys):
    out = tmp_path / "voc.txt"
    pattern = str(kitti_samples / "object/training/image_2/*.png")
    assert cli_main(["slam", "vocab", "--images", pattern, "--out", str(out), "--k", "3", "--levels", "2",
                     "--no-progress"]) == 0
    voc = read_vocabulary(out)
    assert (voc.k, voc.levels, voc.n_words) == (3, 2, 9)
    assert "monocular tracking will fail" in capsys.readouterr().err  # L 2: ORB-SLAM's BoW index is the root
    assert cli_main(["slam", "vocab", "--images", str(tmp_path / "none/*.png"), "--out", str(out)]) == 2


def test_bow_index_nodes_counts_the_groups_orbslam_matches_in(rng):
    """ORB-SLAM groups features by the nodes 4 levels above the words: the root for L <= 4, k^(L-4) nodes of a
    full tree beyond (ORBvoc.txt: k 10, L 6 -> 100)."""
    desc = rng.integers(0, 256, size=(800, 32), dtype=np.uint8)  # no structure: every split has k children
    shallow = build_vocabulary([desc], k=2, levels=4, seed=0)
    deep = build_vocabulary([desc], k=2, levels=6, seed=0)
    assert shallow.bow_index_nodes() == 1
    assert deep.bow_index_nodes() == int((deep.node_levels() == 2).sum())
    assert deep.bow_index_nodes() == 4  # k 2: four nodes at depth 6 - 4 = 2
    assert deep.bow_index_nodes(levels_up=6) == 1


def test_resolve_and_default_vocabulary(tmp_path, monkeypatch, small_vocab, kitti_samples):
    monkeypatch.delenv("PYORBSLAM3_VOCAB", raising=False)
    assert resolve_vocabulary(None) is None
    assert resolve_vocabulary(small_vocab) == small_vocab
    with pytest.raises(DataError, match="slam.vocabulary"):
        resolve_vocabulary(tmp_path / "ORBvoc.txt")
    monkeypatch.setenv("PYORBSLAM3_VOCAB", str(small_vocab))
    assert resolve_vocabulary(None) == small_vocab
    monkeypatch.setenv("PYORBSLAM3_VOCAB", str(tmp_path / "missing.txt"))
    with pytest.raises(DataError, match="PYORBSLAM3_VOCAB"):
        resolve_vocabulary(None)

    calls = []

    def images():
        calls.append(1)
        return sorted((kitti_samples / "object/training/image_2").glob("*.png"))[:2]

    first = default_vocabulary(tmp_path / "cache", images, key="test", k=3, levels=2)
    second = default_vocabulary(tmp_path / "cache", images, key="test", k=3, levels=2)
    assert first == second and first.is_file() and len(calls) == 1
    other = default_vocabulary(tmp_path / "cache", images, key="test", k=3, levels=3)
    assert other != first and len(calls) == 2


def test_vocabulary_loads_and_tracks_in_orbslam(tmp_path, small_vocab, planar_seq, real_calib):
    """The k 4, L 3 vocabulary loads in ORB-SLAM and carries RGB-D tracking (frame-to-keyframe matching
    goes through the bag of words); an empty vocabulary file also 'loads', but then every second frame is
    lost, so the check can fail."""
    settings = write_settings(tmp_path / "s.yaml", settings_from_calib(real_calib, 1242, 375))
    frames = sequence_frames(planar_seq, Mode.RGBD).head(6)
    run = run_orbslam("rgbd", frames, settings, small_vocab, tmp_path / "good", 1242, 375, timeout_s=120)
    assert "Vocabulary loaded!" in run.log_path.read_text()
    assert not run.failed, run.reason
    assert run.ok.all() and run.map_points.min() > 300

    empty = tmp_path / "empty.txt"
    empty.write_text("")
    bad = run_orbslam("rgbd", frames, settings, empty, tmp_path / "bad", 1242, 375, timeout_s=120)
    assert bad.initialised and not bad.ok.all()
    assert bad.failed and "lost" in bad.reason


def test_every_default_builds_a_tree_orbslam_can_match_in():
    """The config's defaults are the builder's (the config floor cannot import slam/), and deep enough for
    ORB-SLAM's BoW groups (L 4, the old default, left the root alone and lost monocular maps)."""
    from pipeline.config.slam import SlamConfig
    from slam.vocabulary import DEFAULT_K, DEFAULT_LEVELS, ORBSLAM_LEVELS_UP

    cfg = SlamConfig()
    assert (cfg.vocab_k, cfg.vocab_levels) == (DEFAULT_K, DEFAULT_LEVELS) == (10, 6)
    assert DEFAULT_LEVELS > ORBSLAM_LEVELS_UP
