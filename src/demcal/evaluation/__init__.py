"""The evaluation layer that calibration and diagnosis both stand on (and that never import each other):
what the model is compared on (elements), running parameter points through the store (evaluator),
the seeds of verification and comparison, coded parameter ranges (factors), sensitivities and
objectives."""
