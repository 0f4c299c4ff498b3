"""impctl: Hogan's impedance controller on emulated Z-80 axis boards.

The subpackages live in the repository's top-level folders: ``reference/`` (float maths of the
paper), ``protocol/`` (CAN message set, parameter records, command limits), ``firmware/`` (Z-80
sources, assembler, golden model), ``emulator/`` (axis board, plant, rig) and ``host/``
(supervisor, scenarios, campaigns, CLI); the installed package maps ``impctl.<name>`` onto
them, and the symbolic links ``impctl/<name>`` show the same tree to static tools (the
import-linter layers contract in pyproject.toml, type checkers, editors).
"""

__version__ = "0.1.0"
