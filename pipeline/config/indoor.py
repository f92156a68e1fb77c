"""Config section ``indoor``: the indoor study (the paper's Table 7, NYUv2), its protocol and sample counts.

The network and its training schedule are the ``completion`` section's (width, crops, batch, epochs, lr, ...);
this section says what is indoor-specific: which protocol, which numbers of sampled points are evaluated, the
range of sample counts a training crop draws from, the depth cap and the held-out train frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pipeline.errors import ConfigError

#: The paper's Table 7 columns (pipeline.nyu.protocol.PAPER_SAMPLE_COUNTS; the config floor does not import it).
DEFAULT_SAMPLES = (100, 300, 500, 1000, 3000, 5000, 10000)


@dataclass(frozen=True)
class IndoorConfig:
    """The indoor study.

    ``protocol``: ``paper`` (full 480x640 frames, the labelled set's 2:1 split) or ``ma`` (resize 240x320,
    centre crop 228x304). ``samples``: the numbers of sampled points evaluated (one Table-7 column each).
    Training draws each crop's number of points log-uniformly from [``train_samples_min``,
    ``train_samples_max``] (sampled over the whole frame, so a count means the same density as at evaluation);
    one model per method serves every count. ``max_depth_m``: the protocols' depth cap [m] (GT beyond it is not
    scored, points are not sampled there, predictions are clipped to it). ``holdout_frames``: at least this many
    frames at the end of the train split (whole scenes in Ma's layout) are held out of training; the learning
    curve is measured on them at ``holdout_samples`` points, never on val or test.
    """

    protocol: Literal["paper", "ma"] = "paper"
    samples: tuple[int, ...] = field(default=DEFAULT_SAMPLES, metadata={"min": 1})
    train_samples_min: int = field(default=100, metadata={"min": 1})
    train_samples_max: int = field(default=10000, metadata={"min": 1})
    max_depth_m: float = field(default=10.0, metadata={"gt": 1})
    holdout_frames: int = field(default=18, metadata={"min": 0})
    holdout_samples: int = field(default=500, metadata={"min": 1})

    def validate(self, prefix: str) -> None:
        key = (prefix + "." if prefix else "")
        if not self.samples:
            raise ConfigError("must list at least one number of sampled points", key + "samples")
        if len(set(self.samples)) != len(self.samples):
            raise ConfigError(f"lists a number twice: {list(self.samples)}", key + "samples")
        if self.train_samples_max < self.train_samples_min:
            raise ConfigError(f"must be >= train_samples_min ({self.train_samples_min}), got "
                              f"{self.train_samples_max}", key + "train_samples_max")


#: The indoor settings that shape trained weights (added to the completion training keys in the training hash).
INDOOR_TRAIN_KEYS = ("protocol", "train_samples_min", "train_samples_max", "max_depth_m", "holdout_frames")
