"""The rig in the loop: the supervisor, scenario runs and their twins, the paper's experiments,
the fault scenarios, the live rig and its benchmark."""
