"""Regenerate the committed scenario folders from crane_cosim.app.scenario.

Run: ``.venv/bin/python scenarios/generate.py`` (a test checks the folders
are up to date). Each folder holds one ``SystemStructure.ssd`` whose FMU
sources point at ``../../fmus/build`` (``crane-cosim build`` fills it).
"""

from __future__ import annotations

from pathlib import Path

from crane_cosim.app.scenario import VARIANTS, crane_system, write_scenario

HERE = Path(__file__).resolve().parent


def main() -> None:
    """Write every variant (the paper's and ``beyond_paper``) into ``scenarios/<name>/``."""
    for name, scenario in VARIANTS.items():
        print(write_scenario(crane_system(scenario), HERE / name))


if __name__ == "__main__":
    main()
