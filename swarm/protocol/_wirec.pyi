# The radio decoder's compiled passes (swarm/protocol/_wirec.c), for the type checker.

def digest_columns(pairs: list[object], known: tuple[str, ...], /) -> tuple[tuple[str, ...], bytes, int] | None: ...
def radio_fields(
    payload: bytes, known: tuple[str, ...], n_modes: int, version: int, max_items: int, /
) -> tuple[
    str, int, int, list[tuple[str, int, int, bytes, int]], tuple[tuple[str, ...], bytes, int] | None, bytes | None, float
] | None: ...
