"""``hil fit``: the software plant's parameters estimated from a bench's own logs (output error)."""
