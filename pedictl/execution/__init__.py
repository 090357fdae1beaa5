"""Running trials: the case catalog, the 1 kHz trial loop and its recorder, the backends, the
campaign (plan, resume, commit) and the executors that run its trials in parallel.

Imports nothing from the store or the CLI: a trial's result is a :class:`pedictl.records.TrialRecord`,
which the caller saves. Kept empty so that importing one module imports only what it needs.
"""
