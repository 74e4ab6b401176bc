"""Generated firmware -> emulation: motor model, network model, co-simulation, scenarios."""

__all__: list[str] = []
