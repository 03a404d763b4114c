"""The native (C, Python-free) FMUs: :mod:`native.generate` and :mod:`native.build`.

Not part of the installed wheel: it builds from the C sources in this folder
(``python -m native.build [OUT_DIR]`` from the repository root, ``docs/native.md``).
"""
