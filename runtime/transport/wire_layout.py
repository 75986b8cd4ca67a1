"""A fixed-size little-endian binary message declared once, as a class body; everything else derived from it.

A message is a subclass of :class:`WireMessage` whose body lists its fields in wire order (see ``wire.py``)::

    class PongMsg(Message, msg_type=7, name="pong"):
        ping_source: int = u32("", "the ping's source id", kw_only=False)
        reserved = pad("I")
        ...

Each field says its struct code, count, unit and meaning, whether it is optional (the bit of the message's
``valid`` byte that says it is present, or NaN for "no value"), and the rule a receiver holds a value to
(:data:`FINITE`, :class:`OneOf`). From that one declaration come the message class (a dataclass: required
fields positional, in wire order, the others keyword-only with their defaults; type checkers see the same
through ``dataclass_transform``), its :class:`Layout` (struct format, offsets, size), encoding, decoding, the
value check of a received payload and the byte tables of ``docs/protocol.md`` (``wire_doc``). The codec of
each layout is generated Python, compiled once at import (:class:`Layout`): as fast as a hand-written
``struct.pack``/``unpack`` for that one message, from nothing but the declaration.

What must hold:
- Encoding writes exactly :attr:`Layout.size` bytes with one precompiled :class:`struct.Struct`, from the
  message's values as they are (ints, floats; a numpy array is read once with ``tolist``): no numpy arithmetic.
  ``encode`` returns new bytes; ``encode_into`` packs the same bytes into a caller's preallocated buffer
  (``pack_into``). A float vector (not a matrix) given as a tuple of the right length is packed as it is.
  A vector of the wrong length is a :class:`ValueError` naming the field, never a shifted payload.
- Decoding a payload of exactly :attr:`Layout.size` bytes never raises. Decoded float vectors are tuples of
  Python floats (a matrix is a tuple of row tuples), integer vectors tuples of ints: immutable, cheap, and
  what ``numpy.asarray`` takes; an optional field whose valid bit is clear is ``None``.
- ``Layout.problem`` returns why a receiver must not act on an unpacked payload, or ``None``: the first
  field (in wire order) whose value breaks its rule. :data:`FINITE` covers every value of the field, also
  when its valid bit is clear (senders write zeros there: a NaN is a malformed payload, not a value to skip).
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Callable, Sequence
from enum import IntEnum
from typing import Any, ClassVar, TypeAlias, dataclass_transform

import numpy as np

#: A float vector as senders give it (a numpy array, a tuple, a list) and as it is decoded (a tuple).
Floats: TypeAlias = "np.ndarray | Sequence[float]"
#: A matrix (row-major on the wire): a 2-D array, or a sequence of rows (decoded: a tuple of row tuples).
Matrix: TypeAlias = "np.ndarray | Sequence[Sequence[float]]"


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


_REQUIRED: Any = _Required()  # the default of a field that has none
_TYPE_NAMES = {"B": "u8", "H": "u16", "I": "u32", "Q": "u64", "q": "i64", "f": "f32"}


# -------------------------------------------------------------------------------------------- value rules
class Finite:
    """Every value of the field is a finite number (NaN and ±infinity are dropped)."""

    def __repr__(self) -> str:
        return "FINITE"


FINITE = Finite()


@dataclasses.dataclass(frozen=True)
class OneOf:
    """The value is one of ``enum``'s members."""

    enum: type[IntEnum]

    @property
    def values(self) -> frozenset[int]:
        return frozenset(int(m) for m in self.enum)

    @property
    def what(self) -> str:
        """``ControlMode`` → ``control mode`` (what a problem calls it)."""
        name = self.enum.__name__
        return "".join(" " + c.lower() if c.isupper() else c for c in name).strip()


Rule = Finite | OneOf


# ------------------------------------------------------------------------------------------------- fields
@dataclasses.dataclass(frozen=True)
class Field:
    """One field: ``code`` is a :mod:`struct` code (``Ns`` for N raw bytes); ``count`` > 1 makes it a vector.

    ``role`` is ``data`` (an attribute of the message), ``reserved`` (zeros on send, ignored on receive) or
    ``valid`` (the bits saying which optional fields are present, computed on send). In a header, ``const``
    is a value every payload carries and ``type`` the message's own type; the other header fields are the
    arguments of :meth:`Layout.encode`."""

    name: str
    code: str
    count: int = 1
    unit: str = ""
    doc: str = ""
    default: Any = _REQUIRED
    rule: Rule | None = None
    valid: int = 0  # the bit of the message's valid field that says this field is present (0: always present)
    nan_if_none: bool = False  # optional without a valid bit: None is sent as NaN ("no value")
    shape: tuple[int, int] | None = None  # a matrix, rows × columns, row-major on the wire
    wraps: bool = False  # an integer (counter) sent modulo 2**bits
    boolean: bool = False  # a u8 0/1 decoded as bool
    role: str = "data"
    kw_only: bool = True
    const: Any = None  # a header field's fixed value (bytes or int)

    @property
    def size(self) -> int:
        return struct.calcsize("<" + self.code) * self.count

    @property
    def is_float(self) -> bool:
        return self.code == "f"

    @property
    def optional(self) -> bool:
        return bool(self.valid) or self.nan_if_none

    @property
    def bit(self) -> int:
        """The index of :attr:`valid` in the valid byte."""
        return self.valid.bit_length() - 1

    @property
    def type_name(self) -> str:
        """``u8``, ``f32[6]``, ``char[3]``: the type as ``docs/protocol.md`` writes it."""
        if self.code.endswith("s"):
            return f"char[{self.code[:-1]}]"
        base = _TYPE_NAMES[self.code]
        return f"{base}[{self.count}]" if self.count > 1 else base

    @property
    def struct_code(self) -> str:
        return f"{self.count}{self.code}" if self.count > 1 else self.code


def _spec(code: str, unit: str, doc: str, n: int, **kw: Any) -> Any:
    return Field("", code, n, unit, doc, **kw)


# The field specifiers of a message body. Each returns a Field (typed Any: the annotation is the attribute's
# type). A field without ``default`` is required and must say ``kw_only=False`` (it is positional, as type
# checkers read it); a field with a default is keyword-only.
def u8(
    unit: str,
    doc: str,
    *,
    default: Any = _REQUIRED,
    rule: Rule | None = None,
    boolean: bool = False,
    kw_only: bool = True,
) -> Any:
    return _spec("B", unit, doc, 1, default=default, rule=rule, boolean=boolean, kw_only=kw_only)


def u16(unit: str, doc: str, *, n: int = 1, default: Any = _REQUIRED, wraps: bool = False, kw_only: bool = True) -> Any:
    return _spec("H", unit, doc, n, default=default, wraps=wraps, kw_only=kw_only)


def u32(unit: str, doc: str, *, default: Any = _REQUIRED, wraps: bool = False, kw_only: bool = True) -> Any:
    return _spec("I", unit, doc, 1, default=default, wraps=wraps, kw_only=kw_only)


def counter(doc: str, *, default: int) -> Any:
    """A u32 count, sent modulo 2³² (``default`` is spelled out: type checkers read it at the call site)."""
    return _spec("I", "", doc, 1, default=default, wraps=True)


def u64(unit: str, doc: str, *, n: int = 1, default: Any = _REQUIRED, kw_only: bool = True) -> Any:
    return _spec("Q", unit, doc, n, default=default, kw_only=kw_only)


def i64(unit: str, doc: str, *, default: Any = _REQUIRED, kw_only: bool = True) -> Any:
    return _spec("q", unit, doc, 1, default=default, kw_only=kw_only)


def f32(
    unit: str,
    doc: str,
    *,
    n: int = 1,
    shape: tuple[int, int] | None = None,
    default: Any = _REQUIRED,
    rule: Rule | None = None,
    valid: int = 0,
    nan_if_none: bool = False,
    kw_only: bool = True,
) -> Any:
    if shape is not None and shape[0] * shape[1] != n:
        raise ValueError(f"a {shape[0]} × {shape[1]} matrix has {shape[0] * shape[1]} values, not {n}")
    return _spec(
        "f",
        unit,
        doc,
        n,
        shape=shape,
        default=default,
        rule=rule,
        valid=valid,
        nan_if_none=nan_if_none,
        kw_only=kw_only,
    )


def pad(code: str) -> Any:
    """Reserved bytes: zeros on send, ignored on receive (``B``, ``H``, ``I`` or ``Ns``)."""
    return Field("", code, 1, "", "0", role="reserved")


def valid_bits() -> Any:
    """The u8 whose bit *k* says the optional field declared with ``valid=1 << k`` is present."""
    return Field("", "B", 1, "", "", role="valid")


# ------------------------------------------------------------------------------------------------ layouts
class Layout:
    """The derived form of one message declaration: struct format, offsets, size, and its codec.

    ``fields`` is the body (after the ``header`` fields) in wire order; :attr:`data_fields` are the ones that
    are attributes of the message (of class ``cls``). The codec is three functions compiled once from the
    declaration, straight-line code as one would write by hand for this one message (``dataclasses`` makes
    ``__init__`` the same way); :attr:`source` is their text:

    - ``encode(msg, *args)``: the payload; ``args`` are the header fields that are neither ``const`` nor the
      ``type`` (for this protocol ``source, seq, send_ns``);
    - ``encode_into(buf, msg, *args)``: the same bytes written into ``buf`` (a preallocated bytearray of at
      least :attr:`size` bytes, e.g. :meth:`buffer`) with ``Struct.pack_into``: no new object per message;
    - ``message(v)``: the message of an unpacked payload ``v`` (header included), not checked;
    - ``problem(v)``: why a receiver must not act on ``v``, or ``None`` (``problem`` itself is ``None`` when the
      layout has no rule to check).
    """

    encode: Callable[..., bytes]
    encode_into: Callable[..., None]
    message: Callable[[tuple[Any, ...]], Any]
    problem: Callable[[tuple[Any, ...]], str | None] | None

    def __init__(
        self,
        msg_type: int,
        name: str,
        header: tuple[Field, ...],
        fields: tuple[Field, ...],
        nonfinite: str = "",
        *,
        cls: type,
    ) -> None:
        self.msg_type = int(msg_type)
        self.name = name
        self.header = header
        self.fields = fields
        self.cls = cls
        self.nonfinite = nonfinite  # how a problem names a non-finite value of this message
        every = header + fields
        self.fmt = "<" + "".join(f.struct_code for f in every)
        self.struct = struct.Struct(self.fmt)
        self.size = self.struct.size
        self.offsets: dict[str, int] = {}
        self._index: dict[str, int] = {}  # position of a field's first value in the unpacked tuple
        off = idx = 0
        for f in every:
            self.offsets[f.name] = off
            self._index[f.name] = idx
            off += f.size
            idx += 1 if f.code.endswith("s") else f.count
        if off != self.size or len(self.offsets) != len(every):
            raise ValueError(f"{name}: fields overlap or repeat a name")
        self.data_fields = tuple(f for f in fields if f.role == "data")
        valid = [f for f in fields if f.role == "valid"]
        if len(valid) > 1 or (any(f.valid for f in fields) and not valid):
            raise ValueError(f"{name}: optional fields with valid bits need exactly one valid field")
        self._valid_at = self._index[valid[0].name] if valid else -1
        self.source = self._compile()

    def buffer(self) -> bytearray:
        """A zeroed buffer of exactly :attr:`size` bytes for :attr:`encode_into`."""
        return bytearray(self.size)

    def index(self, name: str) -> int:
        """Where field ``name``'s first value is in the tuple :attr:`struct` unpacks (header included)."""
        return self._index[name]

    # ------------------------------------------------------------------------------------------- codegen
    def _compile(self) -> str:
        ns: dict[str, Any] = {
            "pack": self.struct.pack,
            "pack_into": self.struct.pack_into,
            "new": object.__new__,
            "cls": self.cls,
            "isfinite": math.isfinite,
        }
        ns["nonfinite"] = self._nonfinite_problem
        params = [f.name for f in self.header if f.const is None and f.role != "type"]
        head = [
            repr(f.const) if f.const is not None else str(self.msg_type) if f.role == "type" else f.name
            for f in self.header
        ]
        prelude: list[str] = []
        args = ", ".join(head + [self._encode_arg(f, ns, prelude) for f in self.fields])
        lines = [f"def encode({', '.join(['m', *params])}):", *prelude, f"    return pack({args})", ""]
        lines += [
            f"def encode_into({', '.join(['buf', 'm', *params])}):",
            *prelude,
            f"    pack_into(buf, 0, {args})",
            "",
        ]
        lines += ["def message(v):", "    m = new(cls)"]
        lines += [f"    m.{f.name} = {self._decode_expr(f, ns)}" for f in self.data_fields]
        lines += ["    return m", ""]
        checks = self._check_lines(ns)
        lines += ["def problem(v):", *checks, "    return None", ""]
        source = "\n".join(lines)
        exec(compile(source, f"<wire layout {self.name}>", "exec"), ns)
        self.encode, self.encode_into, self.message = ns["encode"], ns["encode_into"], ns["message"]
        self.problem = ns["problem"] if checks else None
        return source

    def _encode_arg(self, f: Field, ns: dict[str, Any], prelude: list[str]) -> str:
        """The argument(s) of ``pack`` for field ``f`` of message ``m``; a vector's reading goes in ``prelude``.

        A float vector that is already a tuple of the right length (what decoding and the per-tick code give)
        is packed as it is; anything else (an array, a list, rows, ``None``, a wrong length) goes through its
        helper, which converts it once or raises the field's :class:`ValueError`."""
        if f.role == "reserved":
            return repr(b"\0" * int(f.code[:-1])) if f.code.endswith("s") else ", ".join(["0"] * f.count)
        if f.role == "valid":
            bits = [f"({g.valid} if m.{g.name} is not None else 0)" for g in self.fields if g.valid]
            return " | ".join(bits) or "0"
        attr = f"m.{f.name}"
        if f.count > 1:
            helper = f"_{f.name}"
            if f.is_float:
                ns[helper] = _float_vector(f.count, f.shape is not None, _absent(f), f"{self.name}.{f.name}")
                if f.shape is not None:  # a matrix is given as rows (decoded: a tuple of row tuples)
                    return f"*{helper}({attr})"
                prelude.append(f"    {helper}_ = {attr}")
                prelude.append(f"    if {helper}_.__class__ is not tuple or len({helper}_) != {f.count}:")
                prelude.append(f"        {helper}_ = {helper}({helper}_)")
                return f"*{helper}_"
            mask = (1 << (8 * struct.calcsize(f.code))) - 1 if f.wraps else -1
            ns[helper] = _int_vector(f.count, mask, f"{self.name}.{f.name}")
            return f"*{helper}({attr})"
        if f.boolean:
            return f"(1 if {attr} else 0)"
        if f.wraps:
            return f"{attr} & {(1 << (8 * f.size)) - 1:#x}"
        return attr

    def _decode_expr(self, f: Field, ns: dict[str, Any]) -> str:
        i = self._index[f.name]
        if f.count == 1:
            return f"v[{i}] != 0" if f.boolean else f"v[{i}]"
        if f.shape is not None:
            rows, cols = f.shape
            expr = "(" + "".join(f"v[{i + r * cols}:{i + (r + 1) * cols}], " for r in range(rows)) + ")"
        else:
            expr = f"v[{i}:{i + f.count}]"
        return f"{expr} if v[{self._valid_at}] & {f.valid} else None" if f.valid else expr

    def _check_lines(self, ns: dict[str, Any]) -> list[str]:
        """Enum checks, and one finiteness check per run of adjacent :data:`FINITE` fields, in wire order."""
        lines: list[str] = []
        span: list[int] = []  # [start, end) in the unpacked tuple of the current run of finite fields

        def flush() -> None:
            if span:
                # decoded f32 values (|x| ≤ 3.4e38) cannot overflow a float64 sum: the sum is finite if and only
                # if every value is, at a fraction of the cost of testing each one
                a, b = span
                lines.append(f"    if not isfinite(sum(v[{a}:{b}])):\n        return nonfinite(v, {a}, {b})")
                span.clear()

        for f in self.fields:
            i = self._index[f.name]
            if isinstance(f.rule, Finite):
                if span and span[1] == i:
                    span[1] = i + f.count
                else:
                    flush()
                    span[:] = [i, i + f.count]
                continue
            flush()
            if isinstance(f.rule, OneOf):
                ns[f"_known_{f.name}"], ns[f"_unknown_{f.name}"] = f.rule.values, f"unknown {f.rule.what} "
                lines.append(f"    if v[{i}] not in _known_{f.name}:\n        return _unknown_{f.name} + str(v[{i}])")
        flush()
        return lines

    def _nonfinite_problem(self, v: tuple[Any, ...], a: int, b: int) -> str:
        for f in self.fields:
            i = self._index[f.name]
            for k in range(f.count if a <= i < b else 0):
                if not math.isfinite(v[i + k]):
                    where = f"{f.name}[{k}]" if f.count > 1 else f.name
                    return f"{self.nonfinite} ({where} = {v[i + k]})"
        return self.nonfinite

    # -------------------------------------------------------------------------------------------- reading
    def as_dict(self, msg: Any) -> dict[str, Any]:
        """``msg``'s fields JSON-ready: vectors as flat lists, NaN and infinities as ``None``."""
        out: dict[str, Any] = {}
        for f in self.data_fields:
            value = getattr(msg, f.name)
            if value is not None and f.count > 1:
                flat = _float_vector(f.count, f.shape is not None, (), f.name)(value) if f.is_float else list(value)
                value = [x if not f.is_float or math.isfinite(x) else None for x in flat]
            elif isinstance(value, float) and not math.isfinite(value):
                value = None
            elif isinstance(value, IntEnum):
                value = int(value)
            out[f.name] = value
        return out


def _absent(f: Field) -> tuple[float, ...]:
    """What an optional vector that is ``None`` is sent as (empty: ``None`` is not allowed)."""
    if f.valid:
        return (0.0,) * f.count
    if f.nan_if_none:
        return (math.nan,) * f.count
    return ()


def _float_vector(n: int, rows: bool, absent: tuple[float, ...], name: str) -> Callable[[Any], Sequence[float]]:
    """``x`` → a flat sequence of ``n`` numbers (``absent`` for ``None``): an array read once with ``tolist``, a
    tuple or list as it is, a matrix given as rows flattened."""
    ndarray = np.ndarray

    def flat(x: Any) -> Sequence[float]:
        if x is None:
            if absent:
                return absent
            raise ValueError(f"{name} is required (got None)")
        if isinstance(x, ndarray):
            values = x.tolist() if x.ndim == 1 else x.ravel().tolist()
        elif rows:
            values = [c for row in x for c in row]
        else:
            values = x
        if len(values) != n:
            raise ValueError(f"{name} has {len(values)} values, the wire carries {n}")
        return values

    return flat


def _int_vector(n: int, mask: int, name: str) -> Callable[[Any], list[int]]:
    def ints(x: Any) -> list[int]:
        values = x.tolist() if isinstance(x, np.ndarray) else x
        if len(values) != n:
            raise ValueError(f"{name} has {len(values)} values, the wire carries {n}")
        return [int(c) & mask for c in values]

    return ints


# ------------------------------------------------------------------------------------------------ messages
@dataclass_transform(kw_only_default=True, field_specifiers=(u8, u16, u32, counter, u64, i64, f32))
class WireMessage:
    """Base of every message class. A subclass with ``msg_type`` and ``name`` is a message: its body is read
    into its :attr:`layout` and it becomes a dataclass of its data fields. ``header`` (given once, on an
    intermediate base) is the fields every payload starts with."""

    msg_type: ClassVar[int]
    layout: ClassVar[Layout]
    _header: ClassVar[tuple[Field, ...]] = ()

    def __init_subclass__(
        cls,
        *,
        header: tuple[Field, ...] | None = None,
        msg_type: int | None = None,
        name: str = "",
        nonfinite: str = "",
        **kw: Any,
    ) -> None:
        super().__init_subclass__(**kw)
        if header is not None:
            cls._header = header
        if msg_type is None:
            return
        fields = []
        for attr, spec in list(vars(cls).items()):
            if not isinstance(spec, Field):
                continue
            f = dataclasses.replace(spec, name=attr)
            if f.role == "data":
                if f.optional and f.default is not None:
                    raise TypeError(f"{cls.__name__}.{attr}: an optional field's default is None")
                if (f.default is _REQUIRED) == f.kw_only:
                    raise TypeError(
                        f"{cls.__name__}.{attr}: a required field says kw_only=False, a field with a default does not"
                    )
                if f.default is _REQUIRED:
                    setattr(cls, attr, dataclasses.field(kw_only=False))
                else:
                    setattr(cls, attr, dataclasses.field(default=f.default, kw_only=True))
            else:
                delattr(cls, attr)
            fields.append(f)
        if not nonfinite and any(isinstance(f.rule, Finite) for f in fields):
            raise TypeError(f"{cls.__name__}: a message with finite fields says how a problem names them (nonfinite)")
        dataclasses.dataclass(cls)
        cls.msg_type = msg_type
        cls.layout = Layout(msg_type, name, cls._header, tuple(fields), nonfinite, cls=cls)
