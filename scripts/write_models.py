"""Write the committed model files from the builder: models/snake4.xml is the paper's robot (Sec. 8).

    python scripts/write_models.py          # (re)write models/
    python scripts/write_models.py --check  # exit 1 if a committed file differs from the builder
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from snake_mj.model import build_spec
from snake_mj.params import SnakeParams

MODELS = Path(__file__).resolve().parent.parent / "models"


def paper_model_xml() -> str:
    """MJCF of the paper's robot: N = 4, m = 0.1 kg, l = 0.14 m, J = 0.0016 kg m^2; RK4 at 1 ms."""
    return build_spec(SnakeParams(), timestep=1e-3, integrator="rk4").to_xml()


FILES = {"snake4.xml": paper_model_xml}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args(argv)
    stale = []
    for name, make in FILES.items():
        path, text = MODELS / name, make()
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(name)
        else:
            MODELS.mkdir(exist_ok=True)
            path.write_text(text)
            print(f"wrote {path}")
    if stale:
        print("stale: " + ", ".join(stale) + " (run python scripts/write_models.py)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
