"""What identification writes: the summary's schema (:mod:`.summary`, with the folds of
:mod:`.folds`), built once (:mod:`.build`), and the model file (:mod:`.modelfile`)."""
