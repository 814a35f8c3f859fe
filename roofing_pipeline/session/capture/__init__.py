"""`roofing-pipeline init`: a lab's capture folder to a commented session file (docs/init.md).

build_plan finds the layout's trials and decides subjects, statics, masses, cameras and sync
(records.CapturePlan, with a note for every choice, guess and gap); session_text writes the
plan as TOML, or adds what is new to the session file already there (written with
atomic.write_text).
"""

from roofing_pipeline.session.capture.plan import build_plan
from roofing_pipeline.session.capture.records import CapturePlan, CaptureSubject, CaptureTrial, Note
from roofing_pipeline.session.capture.summary import summary_lines
from roofing_pipeline.session.capture.writer import SessionChoices, session_text

__all__ = [
    "CapturePlan",
    "CaptureSubject",
    "CaptureTrial",
    "Note",
    "SessionChoices",
    "build_plan",
    "session_text",
    "summary_lines",
]
