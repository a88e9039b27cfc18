"""Writing a diagnosis result: STUDY/diagnosis/<name>.json and .md."""
from __future__ import annotations

from ..core.fileio import atomic_write, output_folder
from ..core.tables import write_json
from ..study import Study


def write_result(study: Study, name: str, data: dict, markdown_text: str) -> None:
    """STUDY/diagnosis/<name>.json and .md (of this version: an archived one writes into its folder)."""
    out = output_folder(study.outputs, "diagnosis")
    write_json(out, name, data)
    atomic_write(out / f"{name}.md", markdown_text)
