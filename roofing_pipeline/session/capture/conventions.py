"""What `init` recognises in a capture folder and what it assumes, in one place (docs/init.md).

File kinds go by suffix, case-insensitive. Words are matched as words: "Cal01" and
"S1_static" hold a static word, "calibration" and "staticky" do not.
"""

from __future__ import annotations

import re

from roofing_pipeline.config.session import TrialConfig

C3D_SUFFIXES = (".c3d",)
VIDEO_SUFFIXES = (".avi", ".mp4", ".mov", ".mkv")
CALIBRATION_SUFFIXES = (".xcp", ".qca", ".qca.txt", ".toml")
SUBJECT_SUFFIXES = (".mp", ".vsk")  # Vicon model parameters, Vicon labelling skeleton
# A Nexus trial's information file: NAME.Trial.enf (Nexus 2), NAME.enf / NAME.ENF (older).
ENF_SUFFIXES = (".trial.enf", ".enf")
# Between a trial's name and its camera in a video's name: Nexus NAME.2114263.avi, QTM
# NAME_Miqus_3_28503.avi, ours NAME_cam_0.avi.
SEPARATORS = "._- "

# Statics by name: one of these as a word of the trial's name.
STATIC_WORDS = ("static", "cal", "standing", "neutral")
STATIC_WORD = re.compile(r"(?<![a-z])(" + "|".join(STATIC_WORDS) + r")(?![a-z])", re.IGNORECASE)

# [TRIAL_INFO] keys (compared in capitals without '_', ' ' or '-') of a Nexus trial file:
# its type (TYPE as in Nexus, TrialType as pyCGM2's Eclipse set-up), and the sync of its
# videos, fields a lab adds to its Eclipse trials (no Vicon field we know records when
# third-party video starts).
TYPE_KEYS = ("TYPE", "TRIALTYPE")
SYNC_OFFSET_KEYS = ("SYNCOFFSETS", "VIDEOOFFSETS")  # seconds
RATE_RATIO_KEYS = ("RATERATIO", "VIDEORATERATIO")  # mocap samples per video frame
STATIC_TYPE = re.compile(r"(?<![a-z])static(?![a-z])", re.IGNORECASE)


def has_word(pattern: re.Pattern, text: str) -> bool:
    """`pattern` (one of the word patterns above) finds a word of `text`, camelCase words
    apart (StaticTrial holds "static")."""
    return bool(pattern.search(re.sub(r"(?<=[a-z])(?=[A-Z])", "_", text)))


# Two statics are equally still when their stillest seconds' mean marker speeds differ by
# less than this fraction of the smaller: init then says it could not tell them apart.
STILLNESS_TIE_FRACTION = 0.05

# What the session file's loader takes when a trial says nothing of its sync.
DEFAULT_SYNC_OFFSET_S = TrialConfig.sync_offset_s
DEFAULT_RATE_RATIO = TrialConfig.rate_ratio
# Videos whose frame rates differ by less than this fraction are taken as one rate.
FPS_TOLERANCE = 1e-6

SESSION_FILE = "session.toml"  # init's output, in the capture folder unless -o says
