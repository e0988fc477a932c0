"""Every ``pickstation bench`` target (station, planning, data, trials) and the timing helpers
they use. Benchmarks are reached from here, never from the library packages' ``__init__``."""
