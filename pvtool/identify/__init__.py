"""Identification of a programmable-valve boom from rig logs (``pvtool identify``).

The layout follows the method (docs/identification.md): :mod:`.readers` (rig logs in
every format to one checked log), :mod:`.estimation` (preprocessing, stage 1, stage 2
from its starts, one fit), :mod:`.uncertainty` (standard errors and statuses),
:mod:`.evaluation` (validation, cross-validation), :mod:`.results` (summary.json and the
model file), and at the top the named quantities (:mod:`.parameters`), the settings
(:mod:`.settings`) and the pipeline that runs it all in order (:mod:`.pipeline`).
"""
