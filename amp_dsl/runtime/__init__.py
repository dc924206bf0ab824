"""Running checked nets: expression compiler, task frames, hybrid controller, interpreter, traces."""
