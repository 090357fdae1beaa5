"""Parameter search over a case's declared parameters (pedictl tune), on Optuna."""
