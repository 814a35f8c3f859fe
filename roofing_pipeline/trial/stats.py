"""Running marker-error statistics over streamed chunks (bounded memory)."""

from __future__ import annotations

import numpy as np


class ErrorStats:
    """Accumulates per-marker squared errors, maxima and per-frame RMS (all in metres)."""

    def __init__(self, marker_names: tuple[str, ...]) -> None:
        self.marker_names = marker_names
        M = len(marker_names)
        self.sum_sq = np.zeros(M)
        self.count = np.zeros(M, dtype=np.int64)
        self.peak = np.full(M, -np.inf)
        self.frame_rms: list[np.ndarray] = []
        self.frames = 0
        self.solved = 0
        self.restarts = 0
        self.flag_counts: dict[int, int] = {}

    def add(
        self,
        errors_m: np.ndarray,
        flags: np.ndarray,
        solved: np.ndarray,
        restarts: np.ndarray,
    ) -> None:
        present = np.isfinite(errors_m)
        e = np.where(present, errors_m, 0.0)
        self.sum_sq += (e**2).sum(axis=0)
        self.count += present.sum(axis=0)
        self.peak = np.maximum(self.peak, np.where(present, errors_m, -np.inf).max(axis=0))
        n = np.maximum(present.sum(axis=1), 1)
        rms = np.where(present.any(axis=1), np.sqrt((e**2).sum(axis=1) / n), np.nan)
        self.frame_rms.append(rms.astype(np.float32))
        self.frames += len(flags)
        self.solved += int(solved.sum())
        self.restarts += int(restarts.sum())
        for bit in range(16):
            hits = int(((flags >> bit) & 1).sum())
            if hits:
                self.flag_counts[1 << bit] = self.flag_counts.get(1 << bit, 0) + hits

    def summary(self) -> dict:
        """marker_rms_mean_m (mean of per-frame RMS), marker_max_m, worst_marker, per marker RMS."""
        rms = np.concatenate(self.frame_rms) if self.frame_rms else np.zeros(0)
        with np.errstate(invalid="ignore", divide="ignore"):
            per_marker = np.sqrt(self.sum_sq / self.count)
        seen = self.count > 0
        worst = int(np.argmax(np.where(seen, self.peak, -np.inf))) if seen.any() else 0
        return {
            "frames": self.frames,
            "frames_solved": self.solved,
            "random_restarts": self.restarts,
            "marker_rms_mean_m": float(np.nanmean(rms)) if np.isfinite(rms).any() else None,
            "marker_rms_max_m": float(np.nanmax(rms)) if np.isfinite(rms).any() else None,
            "marker_max_m": float(self.peak[worst]) if seen.any() else None,
            "worst_marker": self.marker_names[worst] if seen.any() else None,
            "per_marker_rms_m": {
                n: float(v)
                for n, v, ok in zip(self.marker_names, per_marker, seen, strict=True)
                if ok
            },
            "per_marker_max_m": {
                n: float(v)
                for n, v, ok in zip(self.marker_names, self.peak, seen, strict=True)
                if ok
            },
        }
