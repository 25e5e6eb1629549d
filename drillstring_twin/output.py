"""Writing results: JSON documents and matplotlib figures (shared by every layer's tools).

Imports nothing of the package, so the model, the analysis and the command line can use it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any


def write_json(document: dict[str, Any], target: str) -> None:
    """Write ``document`` indented to the file ``target``, or to standard output for ``-``."""
    text = json.dumps(document, indent=2)
    if target == "-":
        sys.stdout.write(text + "\n")
    else:
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        Path(target).write_text(text + "\n")


def save_figure(figure: Any, path: str | Path) -> Path:
    """Save a matplotlib figure (tight layout, 120 dpi), creating folders; close it."""
    import matplotlib.pyplot as plt

    figure.tight_layout()
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(target, dpi=120)
    plt.close(figure)
    return target
