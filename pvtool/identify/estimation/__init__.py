"""The estimator: preprocessing (:mod:`.preprocess`), the subset of long logs
(:mod:`.subset`), stage 1 (:mod:`.equation_error` on the linear problem of
:mod:`.continuity`, with the deadband search of :mod:`.deadbands` and the knots of
:mod:`.knots`), stage 2 (:mod:`.output_error` on the windows and parametrisation of
:mod:`.shooting`, simulating with :mod:`.pressure_model`), its starts (:mod:`.starts`)
and one whole fit (:mod:`.fit`)."""
