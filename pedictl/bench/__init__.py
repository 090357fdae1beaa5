"""``pedictl bench``: the trial loop's speed (:mod:`.loop`) and whole-process benchmarks
(:mod:`.process`)."""
