"""Assemble BENCHMARKS.md from the summary and each stage's measured results.

Each benchmark script's measured figures live in benchmarks/results/<stage>.md (written by hand
from one run of the script, with the machine and its load noted); this puts them in one page.
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ORDER = ["synth", "ingest", "sync", "calibrate", "reproject", "render", "release", "baseline"]


def main() -> None:
    results = ROOT / "benchmarks" / "results"
    parts = [(results / "_summary.md").read_text().rstrip() + "\n"]
    for stage in ORDER:
        text = (results / f"{stage}.md").read_text().rstrip()
        # Nest each results page under this page's title: every heading one level down.
        parts.append("\n" + re.sub(r"(?m)^(#+) ", r"#\1 ", text) + "\n")
    (ROOT / "BENCHMARKS.md").write_text("".join(parts))


if __name__ == "__main__":
    main()
