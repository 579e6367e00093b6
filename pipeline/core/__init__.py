"""The bottom layer: errors that name the file and the reason (:mod:`.errors`), atomic and
durable writes (:mod:`.fileio`), compiled kernels loaded on first use (:mod:`.jit`), figure
helpers (:mod:`.figures`), phase timing (:mod:`.timing`) and the heap's reuse of freed
memory (:mod:`.heap`). Imports nothing of the project."""
