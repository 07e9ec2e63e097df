"""The uncertainty of a fit: stage 2's robust sandwich (:mod:`.sandwich`), stage 1's
covariance (:mod:`.stage1`) carried into stage 2's by the two-step term (:mod:`.twostep`),
the flow tables' grid term (:mod:`.gridterm`) and the statuses (:mod:`.status`), composed
in one place (:mod:`.compose`)."""
