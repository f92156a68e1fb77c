"""``pipeline run indoor``: the paper's NYUv2 study (Table 7), DenseLiDAR against the single-DCU baseline.

For every number of sampled points (``--samples``, default the paper's 100 ... 10000) each evaluation frame
gets its fixed draw of N valid pixels; the pseudo depth (IP-Basic, indoor fill), DenseLiDAR and the single DCU
(all three designs off: the stand-in for DeepLiDAR) complete it, scored with RMSE [m], REL and delta1
(:mod:`pipeline.eval.indoor_depth`). One model per method serves every count (trained on crops with a
log-uniform number of points, :mod:`pipeline.completion.indoor_train`).

Data: ``--data`` a NYUv2 tree in either layout (:mod:`pipeline.nyu`), default the embedded synthetic indoor
world (rendered on first use). Splits: the labelled file's 2:1 (train / test), Ma's ``train`` / ``val``.
Protocols: ``paper`` (full 480x640 frames) or ``ma`` (240x320, centre crop 228x304).

Weights: ``--train`` trains both methods into ``<out>/indoor/train/<protocol>/<method>/`` (resumable, a
finished training is reused); otherwise ``indoor_<method>.pt`` from ``--weights-dir`` (default
``pipeline/weights/``). Outputs: ``<out>/indoor/summary.json``, ``summary.md``, ``figures/rmse_vs_samples.png``;
the per-frame scores are a per-frame stage (``<out>/indoor/eval/<protocol>/``), so a killed evaluation resumes.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Optional, Sequence

from pipeline.completion.indoor import METHODS, PROTOCOLS
from pipeline.config import ExperimentConfig, load_config
from pipeline.config.completion import CompletionConfig
from pipeline.errors import DataError
from pipeline.fsutil import write_text_atomic
from pipeline.runs.common import DEFAULT_OUT, DataSource, resolve_nyu_data
from pipeline.stages import add_frame_args, positive_int

REPO = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = REPO / "configs" / "indoor_default.yaml"
SHIPPED_WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"


def register(groups) -> None:
    p = groups["run"].add_parser(
        "indoor", help="paper Table 7: NYUv2 RMSE per number of sampled points, DenseLiDAR vs the single DCU",
        description="Train (--train) or load the indoor DenseLiDAR unit and the single-DCU baseline, and score "
                    "both and the pseudo depth at every number of sampled points.")
    p.add_argument("--data", default=None, metavar="PATH",
                   help="NYUv2 tree: the labelled .mat (or a folder holding it) or Ma's nyudepthv2/ folder; "
                   "default: the embedded synthetic indoor world, rendered on first use")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help="output folder (default results/)")
    p.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="experiment YAML (default configs/indoor_default.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set completion.epochs=2 (repeatable)")
    add_frame_args(p)
    p.add_argument("--samples", type=sample_counts, default=None, metavar="N,N,...",
                   help="numbers of sampled points (default: indoor.samples, the paper's 100,...,10000)")
    p.add_argument("--protocol", choices=PROTOCOLS, default=None,
                   help="paper: full 480x640 frames; ma: 240x320, crop 228x304 (default: indoor.protocol)")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--train", action="store_true", help="train both methods here (resumes a killed training)")
    how.add_argument("--weights-dir", type=Path, default=None, metavar="DIR",
                     help="folder holding indoor_denselidar.pt and indoor_dcu.pt (default pipeline/weights/)")
    p.add_argument("--max-frames", type=positive_int, default=None, help="only the first N evaluation frames")
    p.set_defaults(func=run_indoor)


def sample_counts(text: str) -> tuple[int, ...]:
    """An argparse type: ``100,300,500`` -> (100, 300, 500); positive integers, none twice."""
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated integers, e.g. 100,500, got {text!r}") from None
    if not values or any(v < 1 for v in values) or len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"must be distinct positive integers, got {text!r}")
    return values


# ----------------------------------------------------------------------------------------- methods
def method_config(cfg: CompletionConfig, method: str) -> CompletionConfig:
    """The completion settings of ``method``: the config's, with the method's three switches (DenseLiDAR all on,
    the single DCU all off, as ``run ablation``'s baseline)."""
    from pipeline.completion.model import BASELINE_SWITCHES, PAPER_SWITCHES

    switches = {"denselidar": PAPER_SWITCHES, "dcu": BASELINE_SWITCHES}[method]
    return replace(cfg, **asdict(switches))


def eval_split(kind: str) -> str:
    """The split scored: the labelled file's ``test`` third, Ma's ``val``."""
    return "test" if kind == "labelled" else "val"


def check_files(frames: Sequence) -> None:
    """Check every file the run will read from metadata (keys, shapes, dtypes; no frame decoded), so that a bad
    file stops the run before hours of training: DataError naming the first bad one."""
    from pipeline.nyu.files import check_ma_frame, labelled_frame_count

    for f in {f.path: f for f in frames}.values():  # the labelled file once
        (check_ma_frame if f.index is None else labelled_frame_count)(f.path)


def shipped_weights(method: str, weights_dir: Optional[Path]) -> Path:
    """``indoor_<method>.pt`` in ``weights_dir`` (default ``pipeline/weights/``); DataError when absent."""
    path = Path(weights_dir or SHIPPED_WEIGHTS_DIR) / f"indoor_{method}.pt"
    if not path.is_file():
        raise DataError(f"no indoor {method} weights: pass --train to train them, or --weights-dir DIR with "
                        f"indoor_{method}.pt", path)
    return path


def check_weights(path: Path, method: str, protocol: str, max_depth_m: float) -> None:
    """DataError unless ``path`` is an indoor checkpoint of ``method`` trained under ``protocol``."""
    from pipeline.torchutil import load_checkpoint

    meta = load_checkpoint(path)["meta"]
    indoor = meta.get("indoor")
    if not isinstance(indoor, dict) or meta.get("method") not in METHODS:
        raise DataError("not an indoor checkpoint (its meta has no indoor method)", path)
    if meta["method"] != method:
        raise DataError(f"holds the {meta['method']} unit, {method} was expected", path)
    want = asdict(method_config(CompletionConfig(), method))
    for k in ("rectification", "structural_loss", "residual"):
        if bool(meta.get(k, want[k])) != want[k]:
            raise DataError(f"its {k} is {meta.get(k)}, but {method} has {want[k]}", path)
    if indoor.get("protocol") != protocol:
        raise DataError(f"trained under protocol {indoor.get('protocol')!r}, this run evaluates {protocol!r}: pass "
                        f"--protocol {indoor.get('protocol')} or train with --train", path)
    if float(indoor.get("max_depth_m", max_depth_m)) != float(max_depth_m):
        raise DataError(f"trained with max_depth_m {indoor.get('max_depth_m')}, this run uses {max_depth_m}", path)


def train_method(method: str, cfg: ExperimentConfig, src: DataSource, layout, protocol: str, seed: int,
                 out_dir: Path) -> Path:
    """Train ``method`` on the layout's train split into ``out_dir`` (a stage: a finished training with the same
    settings and data is reused, a killed one resumes from ``last.pt``); returns ``model.pt``."""
    from pipeline.completion.indoor_train import IndoorFrames
    from pipeline.completion.train import train_completion
    from pipeline.config.completion import COMPLETION_STAGE_KEYS
    from pipeline.stages import Stage, run_stage

    ccfg = method_config(cfg.completion, method)
    source = IndoorFrames(cfg.indoor, method, protocol)
    frames = layout.frames("train")
    data_input = layout.mat if layout.kind == "labelled" else layout.root / "train"
    stage = Stage(f"train-indoor-{method}", out_dir, ccfg, COMPLETION_STAGE_KEYS, inputs=[data_input],
                  extra={"seed": seed, "method": method, "indoor": source.settings_indoor})

    def work(d: Path) -> dict:
        print(f"training {method} on {len(frames)} train frames ({src.label})", flush=True)
        res = train_completion(frames, ccfg, d, seed=seed, data_label=src.label,
                               progress=lambda m: print(f"{method}: {m}", flush=True), source=source)
        return {"weights": str(res.weights), "final_loss": res.final_loss, "parameters": res.parameters,
                "seconds": res.seconds, "frames": len(frames), "data": src.label, "train_hash": res.train_hash}

    return Path(run_stage(stage, work)["results"]["weights"])


# ----------------------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class IndoorEvalJob:
    """Score one evaluation frame (picklable); items are ``(index in the split, NyuFrame)``."""

    weights: tuple[tuple[str, str], ...]  # (method, checkpoint)
    device: str
    protocol: str
    samples: tuple[int, ...]
    max_depth_m: float

    def settings(self) -> dict:
        """What changes a frame's scores besides its file and the weights' bytes."""
        return {"device": self.device, "protocol": self.protocol, "samples": list(self.samples),
                "max_depth_m": self.max_depth_m, "methods": [m for m, _ in self.weights]}

    def key(self, item) -> str:
        return item[1].name

    def inputs(self, item) -> list[Path]:
        return [item[1].path]

    def __call__(self, item) -> dict:
        from pipeline.completion.indoor import protocol_frame, score_indoor_frame

        index, frame = item
        rgb, depth = protocol_frame(*frame.read(), self.protocol)
        from pipeline.completion.backends import cached_completer

        predictors = {m: cached_completer(w, "torch", self.device) for m, w in self.weights}
        return score_indoor_frame(rgb, depth, index, self.samples, predictors, self.max_depth_m, frame.path)


def indoor_summary(records: Sequence[dict], *, src: DataSource, protocol: str, split: str, samples: Sequence[int],
                   weights: dict[str, Path], cfg: ExperimentConfig) -> dict:
    """``summary.json`` from the per-frame records (in frame order)."""
    from pipeline.runs.indoor_report import (
        LABELS,
        PAPER_LABEL,
        PAPER_TABLE7,
        PROTOCOL_NOTES,
        TRAINING_NOTE,
        average_scores,
        falls_monotonically,
    )

    scores = average_scores(records, ("pseudo", *METHODS), samples)
    methods = {m: scores[m] for m in METHODS}
    return {
        "data": src.label, "synthetic": src.is_synthetic, "protocol": protocol,
        "protocol_note": PROTOCOL_NOTES[protocol].format(max=cfg.indoor.max_depth_m),
        "split": split, "frames": len(records), "samples": [int(n) for n in samples],
        "methods": methods, "pseudo": scores["pseudo"], "labels": LABELS,
        "falls_monotonically": {m: falls_monotonically(methods[m], samples) for m in METHODS},
        "training": TRAINING_NOTE.format(lo=cfg.indoor.train_samples_min, hi=cfg.indoor.train_samples_max),
        "weights": {m: str(p) for m, p in weights.items()},
        "paper": {"source": f"{PAPER_LABEL}: RMSE [m] on real NYUv2, not this data",
                  **{k: {str(n): v for n, v in t.items()} for k, t in PAPER_TABLE7.items()}},
    }


def run_indoor(args: argparse.Namespace) -> int:
    from pipeline.nyu.layouts import NyuLayout
    from pipeline.runs.indoor_figures import plot_rmse_vs_samples
    from pipeline.runs.indoor_report import markdown_summary
    from pipeline.stages import FrameStage, setup_run_log

    cfg = load_config(ExperimentConfig, args.config or DEFAULT_CONFIG, args.overrides)
    protocol = args.protocol or cfg.indoor.protocol
    samples = tuple(args.samples or cfg.indoor.samples)
    if args.train and not args.shard.is_whole:
        raise DataError("--train runs whole: train first, then split the evaluation with --shard")
    if cfg.completion.holdout_drives:
        from pipeline.errors import ConfigError

        raise ConfigError("the indoor study holds out frames with indoor.holdout_frames; set this to 0",
                          "completion.holdout_drives")
    out = args.out / "indoor"
    setup_run_log(out)
    src = resolve_nyu_data(args.data or cfg.data.root, cfg.data.synth_preset, cfg.data.synth_seed, args.workers)
    layout = NyuLayout(src.root)
    split = eval_split(layout.kind)
    items = list(enumerate(layout.frames(split)))[: args.max_frames]
    if not items:
        raise DataError(f"no frames in split {split!r}", src.root)
    check_files([f for _, f in items] + (layout.frames("train") if args.train else []))
    weights = {}
    for method in METHODS:
        if args.train:
            weights[method] = train_method(method, cfg, src, layout, protocol, cfg.run.seed,
                                           out / "train" / protocol / method)
        else:
            weights[method] = shipped_weights(method, args.weights_dir)
        check_weights(weights[method], method, protocol, cfg.indoor.max_depth_m)
    job = IndoorEvalJob(tuple((m, str(weights[m])) for m in METHODS), cfg.completion.device, protocol, samples,
                        cfg.indoor.max_depth_m)
    stage = FrameStage("indoor-eval", out / "eval" / protocol, src.root, weights=[weights[m] for m in METHODS],
                       settings=job.settings())
    res = stage.run(job, items, key=job.key, inputs=job.inputs, workers=args.workers, shard=args.shard,
                    desc=f"indoor {split} ({protocol})", size=lambda it: len(samples))
    if not res.complete:
        print(f"shard {args.shard} done; {res.missing} frames of other shards still to score")
        return 0
    summary = indoor_summary([res.records[job.key(it)] for it in items], src=src, protocol=protocol, split=split,
                             samples=samples, weights=weights, cfg=cfg)
    md = markdown_summary(summary)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_text_atomic(out / "summary.md", md)
    plot_rmse_vs_samples(summary, out / "figures" / "rmse_vs_samples.png")
    print(md)
    print(f"summary: {out / 'summary.json'}")
    return 0
