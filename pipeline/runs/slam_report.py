"""``run slam``'s results as typed values: the modes, each run's scores, each mode's summary, the paper's Table 6
and ``summary.md``.

:mod:`pipeline.runs.slam` runs ORB-SLAM and writes the files: a :class:`RunRecord` per run (``runs.json``, the
mode stages' manifests), a :class:`SlamSummary` (``summary.json``) and :func:`markdown_summary` (``summary.md``).
Only :func:`score_run` reads files (the run's trajectory and the ground truth); the rest is pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from pipeline.config.slam import SlamConfig
from pipeline.errors import DataError
from pipeline.report import finite_or_none, markdown_table


@dataclass(frozen=True)
class ModeSpec:
    """One row of the table: ORB-SLAM's sensor mode, the depth source fed to RGB-D, the alignment used to
    score it and the name of its row in the paper's Table 6 (None: not in the paper)."""

    name: str
    sensor: str
    source: Optional[str]
    align: str
    paper_row: Optional[str]
    label: str


MODES: dict[str, ModeSpec] = {
    "mono": ModeSpec("mono", "mono", None, "sim3", "Monocular", "Monocular"),
    "stereo": ModeSpec("stereo", "stereo", None, "none", "Stereo", "Stereo"),
    "rgbd_sparse": ModeSpec("rgbd_sparse", "rgbd", "sparse", "none", "+SparseD", "+SparseD"),
    "rgbd_pseudo": ModeSpec("rgbd_pseudo", "rgbd", "pseudo", "none", None, "+PseudoD (IP-Basic)"),
    "rgbd_dense": ModeSpec("rgbd_dense", "rgbd", "dense", "none", "+OursD(w/o PP)", "+OursD(w/o PP)"),
    "rgbd_dense_pp": ModeSpec("rgbd_dense_pp", "rgbd", "dense_pp", "none", "+OursD(w PP)", "+OursD(w PP)"),
    # the single-DCU baseline (designs off): the paper's Table 6 has no DCU row (its DeepLiDAR row is another model)
    "rgbd_dcu": ModeSpec("rgbd_dcu", "rgbd", "dcu", "none", None, "+DcuD (single-DCU baseline)"),
}

# The paper's Table 6: ORB-SLAM2 on real KITTI odometry 00-10, 25 runs each; (t_rel %, r_rel deg/100 m),
# None = tracking failure ('-'), and the mean matched ORB points per frame (MP).
_PAPER_ROWS = {
    "Monocular": ("0.80/1.32 - - 0.49/0.37 0.70/0.25 0.88/0.90 1.10/0.42 0.89/0.23 3.06/1.41 - 1.01/9.16", 162),
    "Stereo": ("0.71/0.25 1.48/0.21 0.80/0.26 0.80/0.20 0.47/0.15 0.39/0.16 0.47/0.15 0.49/0.28 1.03/0.30 "
               "0.89/0.26 0.66/0.30", 318),
    "+SparseD": ("- - - - - - - - - - -", 0),
    "+DeepLiDARD": ("0.83/0.39 7.41/2.43 1.00/0.37 1.25/0.39 3.83/3.18 1.30/0.36 3.52/1.08 1.08/0.45 2.23/0.60 "
                    "2.44/0.47 2.83/1.01", 359),
    "+OursD(w/o PP)": ("0.81/0.38 45.70/9.24 1.03/0.39 1.24/0.37 1.17/1.29 0.51/0.32 0.57/0.39 0.46/0.38 "
                       "1.33/0.48 0.94/0.35 0.89/0.53", 417),
    "+OursD(w PP)": ("0.70/0.24 19.71/6.21 0.77/0.25 1.13/0.23 0.71/0.47 0.53/0.22 0.43/0.19 0.44/0.25 1.04/0.33 "
                     "0.85/0.25 0.94/0.29", 402),
}


def paper_table6() -> dict[str, dict]:
    """``{row: {"seqs": {"00": (t_rel, r_rel) | None, ..., "10": ...}, "mp": int}}`` (the paper's Table 6)."""
    out = {}
    for row, (cells, mp) in _PAPER_ROWS.items():
        seqs = {}
        for i, cell in enumerate(cells.split()):
            seqs[f"{i:02d}"] = None if cell == "-" else tuple(float(x) for x in cell.split("/"))
        out[row] = {"seqs": seqs, "mp": mp}
    return out


# ----------------------------------------------------------------------------------------- runs
def _fmt(x: Optional[float], digits: int = 2) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


@dataclass(frozen=True)
class RunRecord:
    """One ORB-SLAM run of a mode: tracking figures of every run, the devkit's errors of a run that did not fail.

    The tracking fields are :meth:`slam.orbslam.SlamRun.summary`'s; t_rel [%], r_rel [deg/100 m], APE RMSE [m],
    the alignment's scale and the number of scored segments are None / 0 for a failed or unscored run, and
    ``not_scored`` says why a tracked run has no t_rel.
    """

    run: int
    failed: bool
    reason: Optional[str]
    returncode: Optional[int]
    frames: int
    tracked_frac: float
    trajectory_frames: int
    matched_points: float
    fps: Optional[float]
    wall_s: float
    log: str
    t_rel_pct: Optional[float] = None
    r_rel_deg_per_100m: Optional[float] = None
    ape_rmse_m: Optional[float] = None
    scale: Optional[float] = None
    segments: int = 0
    trajectory: Optional[str] = None
    not_scored: Optional[str] = None

    def to_json(self) -> dict:
        """The ``runs.json`` record, keys in field order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_json(cls, d: Mapping) -> "RunRecord":
        """A record read back from ``runs.json`` or a mode stage's manifest; ValueError for other keys."""
        names = [f.name for f in fields(cls)]
        if set(d) != set(names):
            missing, extra = sorted(set(names) - set(d)), sorted(set(d) - set(names))
            raise ValueError(f"not a run record: missing {missing}, unknown {extra}")
        return cls(**{k: d[k] for k in names})

    def state(self) -> str:
        """The run's outcome in words, for the log."""
        if self.failed:
            return f"failed: {self.reason}"
        if self.t_rel_pct is None:
            return f"not scored: {self.not_scored} (APE {_fmt(self.ape_rmse_m, 3)} m)"
        return (f"t_rel {self.t_rel_pct:.2f} %, r_rel {self.r_rel_deg_per_100m:.2f} deg/100m, "
                f"APE {self.ape_rmse_m:.2f} m")


_TRACKING_KEYS = ("failed", "reason", "returncode", "frames", "tracked_frac", "trajectory_frames", "matched_points",
                  "fps", "wall_s", "log")


def score_run(run, k: int, spec: ModeSpec, traj_path: Path, gt_path: Path, times_path: Path) -> RunRecord:
    """Run ``k``'s record: tracking figures, and t_rel / r_rel / APE for a run that did not fail.

    ``run`` is a :class:`slam.orbslam.SlamRun`; its TUM trajectory ``traj_path`` (``run_<k>.tum``: camera 0, the
    tracked frames only, at their ``times.txt`` timestamps) is paired by timestamp with the KITTI ground truth
    ``gt_path`` timed by ``times_path`` and scored with the mode's alignment. A segment counts only when its
    first and last frames were tracked: the held poses of the KITTI file (``run_<k>.txt``) are never scored.
    The record's ``trajectory`` is ``traj_path``.
    """
    from pipeline.eval.odometry_files import evaluate_odometry_files

    s = run.summary()
    rec = RunRecord(run=k, **{key: s[key] for key in _TRACKING_KEYS})
    if run.failed:
        return rec
    rec = replace(rec, trajectory=str(traj_path))
    try:
        res, _, _ = evaluate_odometry_files(gt_path, traj_path, spec.align, fmt="tum", times_path=times_path)
    except DataError as e:
        # tracked, but the trajectory cannot be scored (e.g. a Sim(3) alignment of a straight-line path)
        return replace(rec, not_scored=e.message)
    segments = len(res.segments)
    return replace(rec, t_rel_pct=finite_or_none(res.t_rel_pct),
                   r_rel_deg_per_100m=finite_or_none(res.r_rel_deg_per_100m),
                   ape_rmse_m=finite_or_none(res.ape_rmse_m), scale=float(res.scale), segments=segments,
                   not_scored=None if segments else "no segment of 100 m")


# ----------------------------------------------------------------------------------------- summary
@dataclass(frozen=True)
class MeanStd:
    """Mean and (population) standard deviation of a value over runs; None when no run had the value."""

    mean: Optional[float]
    std: Optional[float]

    def to_json(self) -> dict[str, Optional[float]]:
        return {"mean": self.mean, "std": self.std}


@dataclass(frozen=True)
class ModeSummary:
    """A mode's entry of ``summary.json``.

    t_rel [%] and r_rel [deg/100 m] over the runs that did not fail; tracked share of frames, matched map
    points per frame (MP) and FPS [Hz] averaged over every run (FPS over the runs that had one).
    """

    runs: int
    failures: int
    t_rel_pct: MeanStd
    r_rel_deg_per_100m: MeanStd
    tracked_frac: Optional[float]
    matched_points: Optional[float]
    fps: Optional[float]

    @property
    def all_failed(self) -> bool:
        return self.failures == self.runs

    def to_json(self) -> dict:
        """``{"runs", "failures", "t_rel_pct": {mean, std}, "r_rel_deg_per_100m": {..}, "tracked_frac",
        "matched_points", "fps"}``."""
        return {"runs": self.runs, "failures": self.failures, "t_rel_pct": self.t_rel_pct.to_json(),
                "r_rel_deg_per_100m": self.r_rel_deg_per_100m.to_json(), "tracked_frac": self.tracked_frac,
                "matched_points": self.matched_points, "fps": self.fps}


def summarise_mode(records: Sequence[RunRecord]) -> ModeSummary:
    """A mode's summary of its runs' records (see :class:`ModeSummary` for what is averaged over which runs)."""
    ok = [r for r in records if not r.failed]

    def stat(key: str) -> MeanStd:
        vals = [getattr(r, key) for r in ok if getattr(r, key) is not None]
        return MeanStd(float(np.mean(vals)) if vals else None, float(np.std(vals)) if vals else None)

    fps = [r.fps for r in records if r.fps is not None]
    return ModeSummary(
        runs=len(records), failures=len(records) - len(ok), t_rel_pct=stat("t_rel_pct"),
        r_rel_deg_per_100m=stat("r_rel_deg_per_100m"),
        tracked_frac=float(np.mean([r.tracked_frac for r in records])) if records else None,
        matched_points=float(np.mean([r.matched_points for r in records])) if records else None,
        fps=float(np.mean(fps)) if fps else None)


@dataclass(frozen=True)
class SlamSummary:
    """``summary.json`` of ``run slam``: the sequence, where its data came from and each mode's summary."""

    seq: str
    data: str
    modes: Mapping[str, ModeSummary]

    def to_json(self) -> dict:
        return {"seq": self.seq, "data": self.data, "modes": {m: s.to_json() for m, s in self.modes.items()}}


# ----------------------------------------------------------------------------------------- report
def _cell(entry: ModeSummary, records: Sequence[RunRecord] = ()) -> str:
    """``t ± s / r ± s`` of a mode; '-' when every run failed; n/a (why) when no run could be scored."""
    if entry.all_failed:
        return "-"
    t, r = entry.t_rel_pct, entry.r_rel_deg_per_100m
    if t.mean is None:
        why = sorted({rec.not_scored for rec in records if not rec.failed and rec.not_scored})
        return f"n/a ({'; '.join(why) or 'not scored'})"
    several = entry.runs - entry.failures > 1

    def one(s: MeanStd) -> str:
        return f"{s.mean:.2f}" + (f" ± {s.std:.2f}" if several else "")

    return f"{one(t)} / {one(r)}"


def _paper_cell(row: Optional[str], seq: Optional[str], table: dict) -> str:
    if row is None:
        return "not in the paper"
    if seq is None or seq not in table[row]["seqs"]:
        return "n/a"
    v = table[row]["seqs"][seq]
    return "-" if v is None else f"{v[0]:.2f}/{v[1]:.2f}"


def feed_note(cfg: SlamConfig) -> str:
    """How frames were fed to ORB-SLAM, in words (for the report)."""
    if not cfg.pace:
        return "Frames were fed as fast as ORB-SLAM tracked them (no pacing)."
    if cfg.pace_factor == 1.0:
        return "Frames were fed at the sequence's rate (real time), as ORB-SLAM's KITTI examples do."
    return (f"Frames were fed at 1/{cfg.pace_factor:g} of the sequence's rate (slam.pace_factor "
            f"{cfg.pace_factor:g}), giving ORB-SLAM's mapping threads {cfg.pace_factor:g}x the real-time budget.")


def _held_note(records: Optional[Mapping[str, Sequence[RunRecord]]]) -> str:
    """How many frames the KITTI files of the scored runs hold (not in ORB-SLAM's final trajectory)."""
    held = {m: sum(r.frames - r.trajectory_frames for r in recs if not r.failed)
            for m, recs in (records or {}).items()}
    held = {m: n for m, n in held.items() if n}
    if not held:
        return " Every run that did not fail has every frame in its trajectory." if records else ""
    return " Frames held in the KITTI files (summed over runs): " + ", ".join(f"{m} {n}" for m, n in held.items()) + "."


def markdown_summary(summary: SlamSummary, is_synthetic: bool,
                     records: Optional[Mapping[str, Sequence[RunRecord]]] = None, feed: str = "",
                     kitti_seq: Optional[str] = None) -> str:
    """The paper's Table 6 layout for one sequence, the paper's KITTI numbers beside (labelled).

    ``kitti_seq``: the real KITTI sequence whose figures stand beside (:func:`pipeline.runs.slam.sequence_roles`:
    on KITTI the sequence itself, on the synthetic world the one it plays the role of; None: none, and the paper
    columns say so rather than show another sequence's figures).
    """
    seq = summary.seq
    paper = paper_table6()
    in_paper = kitti_seq is not None and kitti_seq in paper["Stereo"]["seqs"]
    lines = [f"# ORB-SLAM3 on odometry sequence {seq} (the paper's Table 6 layout)", ""]
    lines.append(f"**Data: {summary.data}.**")
    if is_synthetic:
        lines.append("These numbers come from the synthetic world, not from KITTI: they are not KITTI results "
                     "and are not comparable with the paper's columns.")
    if not in_paper:
        where = "sequences 00-10; this sequence stands for none of them, so its paper cells are n/a"
    elif kitti_seq == seq and not is_synthetic:
        where = f"sequence {seq}"
    else:
        where = f"sequence {kitti_seq}, whose role this sequence plays"
    lines += ["", f"The columns marked *paper* are the paper's numbers on real KITTI {where} "
              "(ORB-SLAM2, 25 runs each; Table 6), printed beside for reference only.", ""]
    head = ["t_rel (%) / r_rel (deg/100m)", f"{seq}: this run (mean ± std)", "failed runs", "tracked frames",
            "MP", "FPS", f"paper: KITTI {kitti_seq}" if in_paper else "paper", "paper: MP"]
    rows = []
    for name, entry in summary.modes.items():
        spec = MODES[name]
        mp = paper[spec.paper_row]["mp"] if spec.paper_row else "-"
        tracked = "n/a" if entry.tracked_frac is None else f"{100 * entry.tracked_frac:.1f}%"
        rows.append([spec.label, _cell(entry, (records or {}).get(name, ())), f"{entry.failures}/{entry.runs}",
                     tracked, _fmt(entry.matched_points, 0), _fmt(entry.fps, 1),
                     _paper_cell(spec.paper_row, kitti_seq, paper), str(mp)])
    rows.append(["+DeepLiDARD", "not run here", "", "", "", "", _paper_cell("+DeepLiDARD", kitti_seq, paper),
                 str(paper["+DeepLiDARD"]["mp"])])
    lines.append(markdown_table(head, rows))
    lines += ["", "'-' denotes tracking failure (every run failed). A run fails when ORB-SLAM crashes, never "
              "initialises or is lost for more than the configured share of frames (`slam.max_lost_frac`). "
              "t_rel / r_rel: the KITTI odometry devkit's errors over segments of 100-800 m, mean (± std) over "
              "the runs that did not fail; monocular after a Sim(3) alignment, the others without alignment. "
              "Tracked frames, MP (mean tracked map points per frame) and FPS (1 / mean track time) are means "
              "over every run. ORB-SLAM3 here, ORB-SLAM2 in the paper." + (" " + feed if feed else ""),
              "", "Trajectories (camera 0, in the ground truth's frame) per mode, both read by evo's CLI as they "
              "are: `run_<k>.tum` (TUM: the tracked frames only, at their times.txt timestamps; the scored file, "
              "so a segment counts only when both its ends were tracked) and `run_<k>.txt` (KITTI, 12 columns, "
              "one row per frame; a frame not tracked holds the last tracked pose, so `evo_ape kitti` and the "
              "devkit read it, and charge lost frames to it)." + _held_note(records)]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------- across sequences
@dataclass(frozen=True)
class SequenceRecord:
    """One sequence's runs, as the cross-sequence report takes them.

    ``character``: ``urban``, ``highway``, ``residential_loop`` (the synthetic world's kinds), ``highway`` for
    real KITTI 01, else None. ``kitti_seq``: the real KITTI sequence whose Table 6 figures stand beside it (on
    KITTI the sequence itself; on the synthetic world the one it plays the role of; None: none). ``runs``: mode
    -> its runs' records, in the order the modes ran.
    """

    seq: str
    character: Optional[str]
    kitti_seq: Optional[str]
    frames: int
    runs: Mapping[str, Sequence[RunRecord]]


DENSE_MODES = ("rgbd_dense", "rgbd_dense_pp")
HIGHWAY_RATIO = 2.0
"""The highway's t_rel counts as a large error when it is at least this many times the mode's mean over the
other sequences (the paper's: 45.70 % on KITTI 01 against 0.46-1.33 % elsewhere for +OursD(w/o PP))."""


@dataclass(frozen=True)
class HighwayCheck:
    """A dense mode on the highway against the same mode on the other sequences: t_rel [%] means (None: not
    scored), and the ratio of the two (None when either is missing)."""

    mode: str
    seq: str
    t_rel_pct: Optional[float]
    failures: int
    runs: int
    others_t_rel_pct: Optional[float]
    ratio: Optional[float]

    def to_json(self) -> dict:
        return {"mode": self.mode, "seq": self.seq, "t_rel_pct": self.t_rel_pct, "failures": self.failures,
                "runs": self.runs, "others_t_rel_pct": self.others_t_rel_pct, "ratio": self.ratio}


@dataclass(frozen=True)
class CrossSummary:
    """``sequences.json``: each sequence's mode summaries, the paper's KITTI figures apart, the highway check."""

    data: str
    is_synthetic: bool
    sequences: Mapping[str, SequenceRecord]
    modes: Mapping[str, Mapping[str, ModeSummary]]
    highway: tuple[HighwayCheck, ...]
    observation: str

    def to_json(self) -> dict:
        paper = paper_table6()
        seqs = {}
        for seq, rec in self.sequences.items():
            kitti = {}
            for mode in self.modes[seq]:
                row = MODES[mode].paper_row
                cell = paper[row]["seqs"].get(rec.kitti_seq) if row and rec.kitti_seq else None
                kitti[mode] = (None if row is None or rec.kitti_seq not in paper[row]["seqs"] else
                               "failure" if cell is None else {"t_rel_pct": cell[0], "r_rel_deg_per_100m": cell[1]})
            seqs[seq] = {"character": rec.character, "frames": rec.frames,
                         "modes": {m: e.to_json() for m, e in self.modes[seq].items()},
                         "paper_kitti": {"seq": rec.kitti_seq, "modes": kitti}}
        used = {m for ms in self.modes.values() for m in ms}
        return {"data": self.data, "synthetic": self.is_synthetic, "sequences": seqs,
                "paper_kitti_mp": {m: paper[MODES[m].paper_row]["mp"] for m in MODES if m in used
                                   and MODES[m].paper_row},
                "paper_note": "paper_kitti: the paper's Table 6 on real KITTI (ORB-SLAM2, 25 runs), not these runs",
                "highway": {"checks": [c.to_json() for c in self.highway], "observation": self.observation}}


def _mean_of(values) -> Optional[float]:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def highway_checks(sequences: Sequence[SequenceRecord], modes: Mapping[str, Mapping[str, ModeSummary]]
                   ) -> tuple[HighwayCheck, ...]:
    """Each dense mode on each highway sequence against its mean t_rel over the sequences that are not highways."""
    out = []
    for rec in sequences:
        if rec.character != "highway":
            continue
        for mode in DENSE_MODES:
            if mode not in modes[rec.seq]:
                continue
            here = modes[rec.seq][mode]
            others = _mean_of(modes[o.seq][mode].t_rel_pct.mean for o in sequences
                              if o.character != "highway" and mode in modes[o.seq])
            t = here.t_rel_pct.mean
            ratio = t / others if t is not None and others else None
            out.append(HighwayCheck(mode, rec.seq, t, here.failures, here.runs, others, ratio))
    return tuple(out)


def highway_observation(checks: Sequence[HighwayCheck], sequences: Sequence[SequenceRecord]) -> str:
    """The paper's highway observation (dense depth gives a large error on KITTI 01) checked on these numbers, in
    words computed from them."""
    paper = paper_table6()
    hw = [r for r in sequences if r.character == "highway"]
    if not hw:
        return ("No highway sequence among these, so the paper's highway observation (dense depth with a large "
                "error on KITTI 01) is not checked here.")
    if not checks:
        return (f"No dense-depth mode ran on the highway sequence {hw[0].seq}, so the paper's highway observation "
                "is not checked here.")
    parts = []
    for c in checks:
        label = MODES[c.mode].label
        kitti = next((r.kitti_seq for r in hw if r.seq == c.seq), None)
        ref = paper[MODES[c.mode].paper_row]["seqs"].get(kitti) if kitti else None
        ref_txt = f" (paper, real KITTI {kitti}: {ref[0]:.2f} %)" if ref else ""
        if c.failures == c.runs:
            parts.append(f"{label} failed on every run ({c.runs}) of the highway {c.seq}{ref_txt}: the observation "
                         "holds in its strongest form (tracking lost, not only a large error).")
        elif c.t_rel_pct is None:
            parts.append(f"{label} on the highway {c.seq} could not be scored ({c.failures}/{c.runs} runs failed), "
                         "so the observation is undecided for it.")
        elif c.ratio is None:
            parts.append(f"{label} on the highway {c.seq}: t_rel {c.t_rel_pct:.2f} %{ref_txt}; no other sequence "
                         "was scored with it, so there is nothing to compare with.")
        else:
            verdict = "holds" if c.ratio >= HIGHWAY_RATIO else "does not hold"
            parts.append(f"{label} on the highway {c.seq}: t_rel {c.t_rel_pct:.2f} % against {c.others_t_rel_pct:.2f} "
                         f"% on the other sequences (mean), {c.ratio:.1f}x{ref_txt}; the paper's observation (a large "
                         f"error on the highway, taken as at least {HIGHWAY_RATIO:g}x) {verdict} here.")
    return " ".join(parts)


def summarise_sequences(sequences: Sequence[SequenceRecord], data: str, is_synthetic: bool) -> CrossSummary:
    """The cross-sequence summary of the sequences' run records (pure: nothing is read)."""
    if len({r.seq for r in sequences}) != len(sequences):
        raise ValueError("a sequence appears twice")
    modes = {r.seq: {m: summarise_mode(recs) for m, recs in r.runs.items()} for r in sequences}
    checks = highway_checks(sequences, modes)
    return CrossSummary(data, is_synthetic, {r.seq: r for r in sequences}, modes, checks,
                        highway_observation(checks, sequences))


CHARACTER_WORDS = {"urban": "urban", "highway": "highway", "residential_loop": "residential loop"}


def _ms(s: MeanStd, several: bool) -> str:
    return "n/a" if s.mean is None else f"{s.mean:.2f}" + (f" ± {s.std:.2f}" if several else "")


def sequences_markdown(cross: CrossSummary) -> str:
    """``sequences.md``: the paper's Table 6 across sequences, these runs apart from the paper's KITTI figures."""
    paper = paper_table6()
    lines = ["# ORB-SLAM3 across odometry sequences (the paper's Table 6)", "", f"**Data: {cross.data}.**"]
    if cross.is_synthetic:
        lines.append("These numbers come from the synthetic world, not from KITTI: they are not KITTI results. "
                     "On the synthetic world 02 (a highway) plays the role of KITTI's 01 and 03 (a residential "
                     "loop) that of a residential loop such as KITTI's 07; the *paper* columns show the paper's "
                     "figures for that KITTI sequence, for reference only.")
    else:
        lines.append("The *paper* columns are the paper's figures for the same KITTI sequence, for reference.")
    head = ["sequence", "kind", "mode", "t_rel [%]", "r_rel [deg/100m]", "failed runs", "tracked frames", "MP",
            "paper: KITTI seq", "paper: t_rel / r_rel", "paper: MP"]
    rows = []
    for seq, rec in cross.sequences.items():
        for mode, e in cross.modes[seq].items():
            spec = MODES[mode]
            several = e.runs - e.failures > 1
            if e.all_failed:
                t = r = "-"
            else:
                t, r = _ms(e.t_rel_pct, several), _ms(e.r_rel_deg_per_100m, several)
            tracked = "n/a" if e.tracked_frac is None else f"{100 * e.tracked_frac:.1f}%"
            kitti = rec.kitti_seq or "-"
            pcell = ("not in the paper" if spec.paper_row is None else
                     "-" if rec.kitti_seq is None else _paper_cell(spec.paper_row, rec.kitti_seq, paper))
            pmp = str(paper[spec.paper_row]["mp"]) if spec.paper_row else "-"
            rows.append([seq, CHARACTER_WORDS.get(rec.character or "", rec.character or "-"), spec.label, t, r,
                         f"{e.failures}/{e.runs}", tracked, _fmt(e.matched_points, 0), kitti, pcell, pmp])
    lines += ["", markdown_table(head, rows), ""]
    lines.append("t_rel / r_rel: mean ± std (population) over the runs that did not fail, the KITTI devkit's errors "
                 "over 100-800 m segments (monocular after a Sim(3) alignment); '-': every run failed; n/a: no run "
                 "could be scored (e.g. a sequence shorter than 100 m). Tracked frames and MP (mean tracked map "
                 "points per frame) are means over every run. The paper's columns are its Table 6 on real KITTI "
                 "(ORB-SLAM2, 25 runs; its MP is one figure per mode over all sequences), never these runs.")
    lines += ["", "## The highway", "", cross.observation]
    frames = ", ".join(f"{seq} {rec.frames}" for seq, rec in cross.sequences.items())
    lines += ["", f"Frames per sequence: {frames}. Per-sequence details: `<seq>/summary.md`."]
    return "\n".join(lines) + "\n"


__all__ = ["ModeSpec", "MODES", "paper_table6", "RunRecord", "score_run", "MeanStd", "ModeSummary",
           "summarise_mode", "SlamSummary", "feed_note", "markdown_summary", "SequenceRecord", "HighwayCheck",
           "CrossSummary", "highway_checks", "highway_observation", "summarise_sequences", "sequences_markdown"]
