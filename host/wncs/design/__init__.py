"""Measurement -> model -> design: identification, discretisation, PI, delay models, RTT, stability."""

__all__: list[str] = []
