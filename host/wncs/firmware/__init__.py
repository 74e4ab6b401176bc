"""Design -> generated firmware: fixed point, link protocol, boards, code generator, toolchains."""

__all__: list[str] = []
