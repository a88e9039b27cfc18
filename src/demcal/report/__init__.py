"""`demcal report STUDY`: one self-contained HTML page (every image embedded, opens offline) with the
PNG figures, the tables as CSV and Markdown, and the final states as VTK files for ParaView, covering
whatever the study has done: comparison per test and model version, the DoE chain, an optimisation,
a surrogate search, the diagnosis and the ladder of model versions."""
from .build import write_report

__all__ = ["write_report"]
