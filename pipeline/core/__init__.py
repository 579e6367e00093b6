"""The bottom layer: errors that name the file and the reason (:mod:`.errors`), atomic and
durable writes (:mod:`.fileio`), compiled kernels loaded on first use (:mod:`.jit`), figure
helpers (:mod:`.figures`) and phase timing (:mod:`.timing`). Imports nothing of the project."""
