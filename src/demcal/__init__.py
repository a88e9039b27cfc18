"""demcal: calibrate discrete-element models against laboratory tests with LIGGGHTS and YADE.

    import demcal
    study = demcal.load("studies/quickstart")   # see demcal.api for what a study can do
"""

__version__ = "0.1.0"


def load(path):
    """A study folder (or its study.toml), validated: a demcal.api.Study (run, calibrate, compare, diagnose,
    add_effect, ladder, uncertainty, report)."""
    from .api import load as load_study  # imported on use: `import demcal` stays light for the command line
    return load_study(path)
