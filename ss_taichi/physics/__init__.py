"""Taichi kernels and the fields they own. Nothing here knows about evolution.

Importing this package defines kernels but compiles and runs nothing; call
``ss_taichi.runtime.init`` (or let a simulator call ``ensure_initialized``) first.
"""
