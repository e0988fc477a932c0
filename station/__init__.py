"""The simulated pick cell: scenarios, the station diagram, objects and clutter, replay, CLI."""
