"""impctl: Hogan's impedance controller on emulated Z-80 axis boards.

The subpackages live in the repository's top-level folders: ``reference/`` (float maths of the
paper), ``firmware/`` (Z-80 sources, assembler, golden model), ``emulator/`` (axis board, plant,
rig), ``protocol/`` (CAN message set) and ``host/`` (supervisor, scenarios, CLI).
"""

__version__ = "0.1.0"
