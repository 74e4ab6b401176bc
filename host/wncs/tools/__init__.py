"""Hardware and reporting tools: serial tools over pyserial, the reproduction report."""

__all__: list[str] = []
