"""Console-and-Markdown output shared by the benchmark scripts."""

from __future__ import annotations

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
