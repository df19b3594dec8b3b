"""Console-and-Markdown output shared by the benchmark scripts."""

from __future__ import annotations

import time
from pathlib import Path


class Lines:
    """``say(text)`` prints a line and keeps it; ``write(path)`` saves them (if path)."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def __call__(self, text: str = "") -> None:
        print(text, flush=True)
        self.lines.append(text)

    def write(self, path: str | None) -> None:
        if path:
            Path(path).write_text("\n".join(self.lines) + "\n")
            print(f"wrote {path}")


def best_of(fn, repeats: int, rounds: int = 5) -> float:
    """Best over ``rounds`` of the mean time of ``repeats`` calls of ``fn`` (s)."""
    out = []
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(repeats):
            fn()
        out.append((time.perf_counter() - t) / repeats)
    return min(out)
