"""Experiments at scale: experiment files (:mod:`.config`), the SQLite results store (:mod:`.store`), the local
and Ray backends (:mod:`.runner`) and the thesis' analyses (:mod:`.analysis`). See ``docs/experiments.md``."""
