"""Meshes to views, as pure functions on numpy arrays: reading meshes (:mod:`.meshio`), the
unit cube (:mod:`.normalize`), voxels (:mod:`.voxelize`), the rigs of views (:mod:`.rig`),
depth rendering (:mod:`.render`, :mod:`.raster`) and its 8-bit encoding (:mod:`.depth`),
the optional channels (:mod:`.channels`), cameras (:mod:`.cameras`), entropy
(:mod:`.entropy`), peaks (:mod:`.peaks`) and point clouds (:mod:`.points`)."""
