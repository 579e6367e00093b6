"""Datasets and shards: scanning a mesh collection (:mod:`.dataset`, :mod:`.listing`),
building a split (:mod:`.build` with :mod:`.plan`, :mod:`.tasks`, :mod:`.objects`,
:mod:`.fingerprint`, :mod:`.cluster`, :mod:`.lock`), the shard format and its reader
(:mod:`.shards`), storage (:mod:`.store`), verification (:mod:`.verify`), the dataset card
(:mod:`.card`), exports (:mod:`.export`) and synthetic meshes (:mod:`.synthetic`)."""
