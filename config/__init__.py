"""The configs shipped with cil (package data): ``cil launch default``, ``cil launch paper``.

Installed with the package, so they are found from any directory; ``cil launch --list`` names
them. The lookup lives in ``runtime.config_files``.
"""
