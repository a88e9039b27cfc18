"""Write docs/tutorial.md by running its commands: every output in the tutorial is what the command printed.

    python3 scripts/tutorial.py            # runs the tutorial in a scratch folder (about a minute on 2 cores)

tests/test_tutorial.py runs the same STEPS, as written, and checks what the text says they show.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "docs" / "tutorial.md"

INTRO = """# Tutorial: your own material, from measurements to a diagnosed model

Glass beads of 1.5 mm radius on a steel plate. The laboratory tilted the plate under a single bead and
under a sled of three glued beads (it cannot roll) and reports, over five repeats, the tilt at which the
sled slides, 27.4 ± 0.5°, and the tilt at which the bead rolls, 6.7 ± 0.5°. (The numbers were made by
a hand-written LIGGGHTS deck standing in for a laboratory, `benchmarks/diagnosis_cases/incline_lab.py`,
with its own procedure and onset rule: demcal never saw how.) What follows runs in about a minute on
two cores; every output below is what the command printed (`scripts/tutorial.py` writes this page by
running them, and `tests/test_tutorial.py` runs them as written).
"""

# (kind, payload, text before it): "sh" runs a command; "edit" replaces one text of the study file by another
STEPS = [
    ("sh", "demcal init beads --geometry inclined_plane",
     "## 1. A study for the test\n\n`demcal init` writes a study for one geometry (`demcal init --list` shows "
     "them); the inclined plane runs on LIGGGHTS only, so no `--solver` is needed."),
    ("edit", ('sliding_onset_angle_deg = {value = "placeholder", std = "placeholder", n = 1}',
              "sliding_onset_angle_deg = {value = 27.4, std = 0.5, n = 5}"),
     "## 2. The measurements\n\nIn `beads/study.toml`, the two measurements `init` left as placeholders "
     "(both are targets of the calibration it wrote) become the laboratory's:"),
    ("edit", ('rolling_onset_angle_deg = {value = "placeholder", std = "placeholder", n = 1}',
              "rolling_onset_angle_deg = {value = 6.7, std = 0.5, n = 5}"), ""),
    ("sh", "demcal validate beads",
     "The material (`[material]`), the plate (`[wall]`) and the procedure (`[tests.conditions]`) are "
     "`init`'s defaults here; for your own material, replace them too. Then check the file:"),
    ("sh", "demcal calibrate beads",
     "## 3. Calibrate\n\nThe model `init` wrote has sliding friction only; least squares fits the plate "
     "friction `friction_pw` (its range is in `[parameters]`):"),
    ("sh", "demcal compare beads",
     "The sliding tilt is met; the rolling tilt is not, and no value of `friction_pw` could meet it. "
     "`compare` says where the model fails:"),
    ("sh", "demcal diagnose beads",
     "## 4. What is missing\n\n`diagnose` tries each effect the model lacks: it refits the calibrated "
     "parameters together with the effect's, with real runs, and ranks the effects by the refits' error "
     "(and AIC). Effects no test of the study can respond to are not candidates:"),
    ("sh", "demcal add-effect beads rolling_resistance",
     "## 5. Switch it on and calibrate again\n\nThe previous version is kept; the effect's parameters start "
     "where the diagnosis's refit put them:"),
    ("sh", "demcal calibrate beads", ""),
    ("sh", "demcal ladder beads",
     "The error ladder: each model version with its error, AIC/BIC and the solver runs it took:"),
    ("sh", "demcal report beads",
     "## 6. The report\n\nOne self-contained HTML page with every figure and table (open it in a browser):"),
]

OUTRO = """## What next

- Your own tests: `demcal init` writes one test; copy its `[[tests]]` table for more (a drop test, a
  heap: `demcal geometries` lists their conditions and responses). The diagnosis tells effects apart
  only where the tests respond differently to them; when it cannot, it says which test would.
- The same study from Python: `study = demcal.load("beads")`, `study.compare().to_pandas()`
  ([api.md](api.md)).
- The other calibration methods (the papers' DoE chain, Optuna, a surrogate): the `method` line of
  `[calibration]`, README *Calibration*.
"""


def run_steps(folder: Path, demcal: str) -> list[tuple[str, str, str, str, float]]:
    """Run STEPS in `folder`; returns (kind, shown, text, output, seconds) per step. A command that fails
    stops the run (AssertionError with its output)."""
    done = []
    for kind, payload, text in STEPS:
        if kind == "sh":
            start = time.time()
            args = payload.split()
            out = subprocess.run([demcal, *args[1:]], cwd=folder, capture_output=True, text=True,
                                 env={**os.environ, "COLUMNS": "120"})
            output = (out.stdout + out.stderr).replace(str(folder) + "/", "")
            if out.returncode != 0:
                raise AssertionError(f"{payload} failed ({out.returncode}):\n{output}")
            done.append((kind, payload, text, output, time.time() - start))
        else:
            old, new = payload
            study = folder / "beads" / "study.toml"
            content = study.read_text()
            if old not in content:
                raise AssertionError(f"the tutorial's edit no longer applies: {old!r} is not in {study}")
            study.write_text(content.replace(old, new, 1))
            done.append((kind, f"{old}\n->\n{new}", text, new, 0.0))
    return done


def page(done) -> str:
    parts = [INTRO]
    for kind, shown, text, output, seconds in done:
        if text:
            parts.append(text + "\n")
        if kind == "sh":
            parts.append(f"```\n$ {shown}\n{output.rstrip()}\n```\n")
        else:
            parts.append(f"```toml\n{output}\n```\n")
    total = sum(d[4] for d in done)
    parts.append(OUTRO)
    parts.append(f"_All commands: {total:.0f} s on this machine._\n")
    return "\n".join(parts)


def main() -> int:
    demcal = shutil.which("demcal") or str(Path(sys.executable).with_name("demcal"))
    with tempfile.TemporaryDirectory() as scratch:
        done = run_steps(Path(scratch), demcal)
    text = page(done)
    text = re.sub(r"/tmp/[^\s)]*", "…", text)  # no path of the machine that ran it
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(text)
    print(f"wrote {OUT.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
