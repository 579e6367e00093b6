"""MORE's models and what is done with them (PyTorch): the networks (:mod:`.models`,
:mod:`.sparseconv`), their training (:mod:`.train`, :mod:`.torchdata`, :mod:`.viewcache`,
:mod:`.augment`), view utilities and their cross-fitted labels (:mod:`.utility`,
:mod:`.crossfit`), view selection (:mod:`.selection`), adaptive views (:mod:`.adaptive`),
the pose (:mod:`.pose`), prediction (:mod:`.infer`, :mod:`.scene`) and the evaluation
(:mod:`.evaluate`, :mod:`.plots`)."""
