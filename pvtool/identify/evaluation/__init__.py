"""How well an identified model predicts: the NRMSE fit (:mod:`.nrmse`), the free-run
validation on a held-out log (:mod:`.validate`) and leave-one-log-out cross-validation
(:mod:`.crossval`)."""
