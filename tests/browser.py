"""Look at a report page as a person would: headless Chromium loads it from disk, runs its script
(which counts the images that loaded) and takes a screenshot."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--disable-background-networking",
         "--virtual-time-budget=15000"]


def chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    assert found, "chromium missing: `make test` installs it (apt-get install -y chromium)"
    return found


def look_at(page: Path, screenshot: Path, height_px: int = 12000) -> dict:
    """Counts of figures loaded / present (from the page's own script) and the screenshot's path."""
    url = page.resolve().as_uri()
    dom = subprocess.run([chromium(), *FLAGS, "--dump-dom", url], capture_output=True, text=True, timeout=180).stdout
    loaded = re.search(r'data-figures-loaded="(\d+)"', dom)
    total = re.search(r'data-figures-total="(\d+)"', dom)
    subprocess.run([chromium(), *FLAGS, f"--window-size=1280,{height_px}", f"--screenshot={screenshot}", url],
                   capture_output=True, timeout=180)
    keep = os.environ.get("DEMCAL_SCREENSHOTS")  # a folder to keep the screenshots in, to look at them
    if keep and screenshot.is_file():
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(screenshot, Path(keep) / screenshot.name)
    return {"loaded": int(loaded.group(1)) if loaded else None, "total": int(total.group(1)) if total else None,
            "screenshot": screenshot, "status": re.search(r'id="figure-status"[^>]*>([^<]*)<', dom)}


def non_background_fraction(png: Path) -> float:
    """Share of pixels that are not the (white) background: a blank render is about 0."""
    from PIL import Image
    import numpy as np
    pixels = np.asarray(Image.open(png).convert("RGB"), dtype=float)
    return float(np.mean(np.any(pixels < 245, axis=2)))
