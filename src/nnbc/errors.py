"""nnbc's error types and fault causes (importable from every layer).

Every error nnbc raises on bad input is an :class:`NnbcError`, a ``ValueError``, so
``except ValueError`` keeps working; :class:`InputError` carries the file and the key
path it is about as attributes, and its message reads ``"<source>: <key>: <reason>"``.
"""

from __future__ import annotations

__all__ = ["NnbcError", "InputError"]


class NnbcError(ValueError):
    """Base of every error nnbc raises on bad input or impossible settings.

    Every one has ``source`` (the file or flag, or None) and ``key`` (the dotted key
    path, or None) attributes, so ``except nnbc.NnbcError as e: e.source, e.key``
    works whatever the subclass.
    """

    source: str | None = None
    key: str | None = None


class InputError(NnbcError):
    """Bad input: a file, a key in it, and why.

    Parameters
    ----------
    reason : str
        What is wrong, in one line.
    source : str, optional
        The file (or ``"<defaults>"``, ``"--flag"``) the value came from.
    key : str, optional
        The dotted key path inside it, e.g. ``"compensators.nn-tracking.gamma"``.
    text : str, optional
        The whole message, when a helper has already written it with the source in it
        (e.g. :func:`nnbc.fileio.read_toml`'s ``"FILE: cannot read ..."``); the message is
        then ``text`` instead of ``"<source>: <key>: <reason>"``.
    """

    def __init__(self, reason: str, *, source: str | None = None, key: str | None = None,
                 text: str | None = None):
        self.reason = str(reason)
        self.source = None if source is None else str(source)
        self.key = None if key is None else str(key)
        self.text = None if text is None else str(text)
        super().__init__(self.__str__())

    def __str__(self) -> str:
        if self.text is not None:
            return self.text
        parts = [p for p in (self.source, self.key) if p]
        return ": ".join(parts + [self.reason])

    @classmethod
    def whole(cls, source: str | None = None, key: str | None = None):
        """A factory ``msg -> cls`` for helpers that take an error class and write the
        whole message themselves (``read_toml(path, what, InputError.whole(path))``)."""
        return lambda msg: cls(msg, source=source, key=key, text=msg)

    def rooted(self, root: str) -> "InputError":
        """A copy whose key has its first component replaced by ``root`` (an option
        ``compensator.gamma`` of the table ``compensators.nn-tracking`` becomes
        ``compensators.nn-tracking.gamma``)."""
        rest = self.key.split(".", 1)[1] if self.key and "." in self.key else None
        return type(self)(self.reason, source=self.source,
                          key=f"{root}.{rest}" if rest else root)

    def prefixed_key(self, key_prefix: str | None) -> str | None:
        """The key with ``key_prefix`` in front (the prefix alone if there is no key)."""
        if not key_prefix:
            return self.key
        return f"{key_prefix}.{self.key}" if self.key else key_prefix

    def located(self, source: str | None = None, key_prefix: str | None = None) -> "InputError":
        """A copy with ``source`` set (if given) and ``key_prefix`` prepended to the key."""
        return type(self)(self.reason, source=source or self.source,
                          key=self.prefixed_key(key_prefix))
