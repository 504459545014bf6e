"""Translate the compiled kernel stages (:mod:`nnbc.kernels`) to C99, from their Python
source (its AST), in the same order of operations.

Every ``@njit`` stage a composition calls becomes one ``static inline`` C function,
named ``nnbc_<module>_<stage>`` and preceded by a comment with the stage's module, name
and the first line of its docstring (the trace); the comments of the Python body are
carried over to the statements they precede.  Every binary operation is written inside
its own parentheses, exactly as Python parses it (no reassociation, no folding of
floating-point arithmetic), so with ``double`` and no contraction the C performs the
IEEE-754 operations of the kernel one for one.

What the translation knows at generation time is folded away: integer and boolean
settings (a law code, the layer sizes, ``small``), offsets into the parameter and state
arrays, and comparisons of baked constants; a stage called with such arguments is
specialised (one C function per distinct set of known arguments).  Floating-point
settings and parameters become named ``#define`` constants (exact hexadecimal
literals), the state array becomes the fields of the C state struct (one per named
region), the parameter arrays become ``static const`` tables.

The subset translated (what the stages use): float and int arithmetic, comparisons,
``and``/``or``/``not``, ``if``/``elif``/``else``, ternaries, ``for`` over ``range`` or
over an array, ``while``, ``min``/``max`` (Python's algorithm: ``max(a, b) = b if b > a
else a``), ``abs``, ``int``, ``float``, ``math.tanh/exp/sqrt/isfinite/copysign``,
``np.floor/isfinite``, indexing of the bound arrays, tuple returns (the first element is
the C return value, the others out-pointers) and calls of other stages.  Anything else
raises :class:`TranslateError` naming the stage, the file and the line.
"""

from __future__ import annotations

import ast
import enum
import functools
import inspect
import io
import math
import textwrap
import tokenize
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TranslateError", "Region", "ArrayMap", "RecordMap", "Translator", "c_literal"]


class TranslateError(ValueError):
    """A stage uses something the translator cannot express in C."""


# ------------------------------------------------------------------ literals
def c_literal(v: float, real: str) -> str:
    """An exact C literal of ``v`` in ``real`` (``v`` rounded to binary32 for float):
    the shortest decimal where it is exact in both Python and C, else hexadecimal."""
    v = float(np.float32(v)) if real == "float" else float(v)
    if not math.isfinite(v):
        raise TranslateError(f"constant {v!r} is not finite")
    suf = "f" if real == "float" else ""
    r = repr(v)
    if "e" not in r and len(r) <= 12 and float(r) == v:
        s = r + suf
    else:
        s = v.hex() + suf
    return f"({s})" if s.startswith("-") else s


# ------------------------------------------------------------------ values
@dataclass(frozen=True)
class Known:
    """A value known at generation time (int, bool or a tuple of them or of floats)."""

    value: object
    cname: str | None = None   # how C spells it, if it has a name (NNBC_FAULT_STATE)


@dataclass(frozen=True)
class Sym:
    """A named floating-point constant (a ``#define``)."""

    name: str
    value: float
    what: str = ""


@dataclass(frozen=True)
class RT:
    """A run-time C expression of type ``real``, ``int`` or ``bool``."""

    code: str
    typ: str


@dataclass(frozen=True)
class Region:
    """A named part of a flat parameter or state array: ``[start, start + size)``;
    ``scalar`` regions are one value (a C scalar), the others C arrays."""

    name: str
    start: int
    size: int = 1
    what: str = ""
    scalar: bool = True


class ArrayMap:
    """How one Python array argument of the stages is spelled in C.

    ``kind``: ``"const"`` (parameters: scalar regions become ``#define`` constants
    ``NNBC_<NAME>``, array regions ``static const`` tables ``NNBC_<NAME>``) or ``"state"``
    (the fields of a struct reached through the pointer ``ptr``: ``ptr->name``)."""

    def __init__(self, label: str, kind: str, regions, values=None, ptr: str = "s",
                 ptr_type: str = "nnbc_ctrl_state", prefix: str = "NNBC_"):
        self.label = label
        self.kind = kind
        self.regions = sorted(regions, key=lambda r: r.start)
        self.values = None if values is None else np.asarray(values, dtype=np.float64)
        self.ptr = ptr
        self.ptr_type = ptr_type
        self.prefix = prefix
        self.length = max((r.start + r.size for r in self.regions), default=0)

    def region(self, i: int) -> Region:
        for r in self.regions:
            if r.start <= i < r.start + r.size:
                return r
        raise KeyError(i)

    def cname(self, r: Region) -> str:
        if self.kind == "const":
            return self.prefix + r.name.upper()
        return f"{self.ptr}->{r.name}"


class RecordMap:
    """A settings record (a ``NamedTuple`` instance): int and bool fields are known,
    float fields become ``#define`` constants ``NNBC_<ALIAS>``."""

    def __init__(self, label: str, record, aliases=None, what=None):
        self.label = label
        self.record = record
        self.aliases = aliases or {}
        self.what = what or {}

    def get(self, name: str):
        v = getattr(self.record, name)
        if isinstance(v, (bool, np.bool_)):
            return Known(bool(v))
        if isinstance(v, (int, np.integer)):
            return Known(int(v))
        return Sym("NNBC_" + self.aliases.get(name, name).upper(), float(v))


@dataclass(frozen=True)
class Unavailable:
    """A parameter the exported code does not have (the true dead-zone edges): a stage
    that reads it cannot be exported, and the error says ``why``."""

    why: str


@dataclass(frozen=True)
class _Ptr:
    """An array parameter of a stage written once: a C pointer."""

    name: str


@dataclass(frozen=True)
class _Mod:
    name: str     # math or numpy


@dataclass(frozen=True)
class _Builtin:
    name: str


@dataclass(frozen=True)
class _Enum:
    """An ``IntEnum`` of :mod:`nnbc.kernels.codes` (``Fault``, ``Kind``, ``Law``, ...): its
    members are integer constants, spelled ``NNBC_<ENUM>_<MEMBER>`` in C."""

    cls: type


@dataclass(frozen=True)
class _Slots:
    """A layout record's slots (``ZP = slots(ZoneParams)``): each field is the constant
    index of that field in its flat array (``p[ZP.h]``)."""

    value: tuple
    name: str


@dataclass
class CFunction:
    """One generated C function."""

    name: str
    text: str
    ret: tuple            # C types of the returned values ('real', 'int')
    flops: int
    stage: str            # module.qualname
    writes: set           # labels of the arrays it writes
    arrays: tuple         # the state ArrayMaps it takes as its pointer parameters
    params: list          # run-time parameters (name, typ)


@dataclass
class _Ctx:
    fn: object
    stage: str
    file: str
    line0: int
    env: dict                     # name -> value
    types: dict = field(default_factory=dict)       # C locals: name -> typ
    reads: set = field(default_factory=set)
    assigned: dict = field(default_factory=dict)    # name -> number of assignments
    runtime_params: list = field(default_factory=list)
    arrays: list = field(default_factory=list)      # state ArrayMaps used (pointer params)
    writes: set = field(default_factory=set)
    rets: list = field(default_factory=list)
    comments: dict = field(default_factory=dict)
    flops: int = 0
    loopvars: set = field(default_factory=set)
    stack: list = field(default_factory=lambda: [0])   # the open blocks
    nblocks: int = 1
    uses: dict = field(default_factory=dict)           # local -> common block prefix


_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Mod: "%",
           ast.BitAnd: "&", ast.BitOr: "|", ast.FloorDiv: "/"}
_CMPOPS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==",
           ast.NotEq: "!="}
_PYCMP = {ast.Lt: lambda a, b: a < b, ast.LtE: lambda a, b: a <= b,
          ast.Gt: lambda a, b: a > b, ast.GtE: lambda a, b: a >= b,
          ast.Eq: lambda a, b: a == b, ast.NotEq: lambda a, b: a != b}
_PYBIN = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
          ast.Mult: lambda a, b: a * b, ast.Mod: lambda a, b: a % b,
          ast.FloorDiv: lambda a, b: a // b, ast.BitAnd: lambda a, b: a & b,
          ast.BitOr: lambda a, b: a | b}


@functools.lru_cache(maxsize=None)
def _parsed(py):
    """The source of a stage, its file and first line, its AST and its comments."""
    try:
        src = textwrap.dedent(inspect.getsource(py))
        file = inspect.getsourcefile(py)
        line0 = inspect.getsourcelines(py)[1]
    except (OSError, TypeError) as exc:
        raise TranslateError(f"{py.__module__}.{py.__qualname__}: no source "
                             f"({exc})") from None
    return src, file, line0, ast.parse(src).body[0], _comments(src)


def _pyfunc(f):
    return getattr(f, "py_func", f)


def _is_stage(v) -> bool:
    """A compiled stage, or one of nnbc.kernels' functions as plain Python (numba's JIT
    disabled)."""
    if hasattr(v, "py_func") and callable(v.py_func):
        return True
    return inspect.isfunction(v) and (v.__module__ or "").startswith("nnbc.kernels")


class Translator:
    """Translate stages to C for one export.

    ``real``: ``"double"`` or ``"float"``; ``known_ints``: global int names with their C
    spelling (the fault codes: ``{"FAULT_STATE": "NNBC_FAULT_STATE", ...}``)."""

    def __init__(self, real: str = "double", known_ints=None, prefix: str = "nnbc",
                 generic=(), real_name: str = "nnbc_real"):
        self.real = real
        self.real_name = real_name
        self.known_ints = dict(known_ints or {})
        self.prefix = prefix
        #: stages written once, their arrays passed as pointers and their integers as
        #: parameters, instead of one specialisation per call (code size: a dot product
        #: called five times)
        self.generic = {_pyfunc(f) for f in generic}
        self.functions: list[CFunction] = []     # in definition order (callees first)
        self._spec: dict = {}
        self._names: dict = {}
        self.constants: dict = {}                # name -> (value, what)
        self.tables: dict = {}                   # name -> (values, what)
        self.libm: set = set()
        self.helpers: set = set()
        #: enum members met (C name -> (value, what)); :attr:`enum_defines` the ones the C
        #: reads at run time
        self.enum_names: dict = {}
        self.enum_defines: dict = {}

    # ---------------------------------------------------------------- public
    def translate(self, fn, bindings: dict, types=None) -> CFunction:
        """The C function of the stage ``fn`` with some of its parameters ``bindings``
        (name -> :class:`Known`, :class:`ArrayMap`, :class:`RecordMap`,
        :class:`Unavailable`); the others are run-time parameters of type real (or as
        ``types`` says: name -> ``"real"``, ``"int"``, ``"bool"``)."""
        return self._specialise(fn, bindings, types or {})

    def expression(self, fn_globals, src: str, env: dict) -> str:
        """A Python expression ``src`` over ``env`` (and the globals ``fn_globals``) in
        C (for the estimate accessors)."""
        ctx = _Ctx(fn=None, stage="<expression>", file="<expression>", line0=0,
                   env=dict(env))
        ctx.globals = fn_globals
        node = ast.parse(src, mode="eval").body
        v = self._expr(node, ctx)
        return self._code(v, ctx, node)

    def source(self) -> str:
        """Every generated function, callees first (and the helpers they use)."""
        helpers = []
        for name, op in (("min", "<"), ("max", ">")):
            if name in self.helpers:
                helpers.append(
                    f"/* {name} of the kernels (numba, Python's algorithm): "
                    f"{name}(a, b) = b {op} a ? b : a */\n"
                    f"static inline {self.real_name} {self.prefix}_{name}("
                    f"{self.real_name} a, {self.real_name} b)\n"
                    f"{{\n    return (b {op} a) ? b : a;\n}}\n")
        body = [f.text for f in self.functions]
        defines = [f"#define {name} {v} /* {what} */"
                   for name, (v, what) in sorted(self.enum_defines.items())]
        return "\n".join((["\n".join(defines) + "\n"] if defines else []) + helpers + body)

    def ctype(self, typ: str) -> str:
        if typ == "ptr":
            return f"{self.real_name} *"
        if typ == "cptr":
            return f"const {self.real_name} *"
        return self.real_name if typ == "real" else "int"

    # ---------------------------------------------------------------- errors
    def _err(self, ctx, node, msg):
        line = ctx.line0 + getattr(node, "lineno", 1) - 1
        raise TranslateError(f"{ctx.stage} ({ctx.file}:{line}): {msg}")

    # ---------------------------------------------------------------- functions
    def _specialise(self, fn, bindings: dict, rt_types: dict) -> CFunction:
        py = _pyfunc(fn)
        src, file, line0, fdef, comments = _parsed(py)
        rt_types = {a.arg: rt_types.get(a.arg, "real") for a in fdef.args.args
                    if a.arg not in bindings}
        rt_types = {k: ("int" if v == "bool" else v) for k, v in rt_types.items()}
        key = (py.__module__, py.__qualname__,
               tuple(sorted((k, self._key(v)) for k, v in bindings.items())),
               tuple(sorted(rt_types.items())))
        if key in self._spec:
            return self._spec[key]
        mod = py.__module__.rsplit(".", 1)[-1]
        base = f"{self.prefix}_{mod}_{py.__name__.lstrip('_')}"
        n = self._names.get(base, 0) + 1
        self._names[base] = n
        cname = base if n == 1 else f"{base}_{n}"
        if not isinstance(fdef, ast.FunctionDef):
            raise TranslateError(f"{py.__module__}.{py.__qualname__}: not a function")
        stage = f"{py.__module__}.{py.__qualname__}"
        ctx = _Ctx(fn=py, stage=stage, file=file, line0=line0, env={})
        ctx.globals = py.__globals__
        ctx.comments = {k: dict(v) for k, v in comments.items()}
        ctx.assigned = _assign_counts(fdef)
        argnames = [a.arg for a in fdef.args.args]
        if fdef.args.vararg or fdef.args.kwonlyargs or fdef.args.kwarg:
            self._err(ctx, fdef, "only positional parameters are translated")
        for a in argnames:
            if a in bindings:
                v = bindings[a]
                if ctx.assigned.get(a):
                    if isinstance(v, (Known, Sym)):  # reassigned: a C parameter after all
                        typ = self._typ(v)
                        ctx.runtime_params.append((a, typ))
                        ctx.types[a] = typ
                        ctx.env[a] = RT(a, typ)
                        continue
                    self._err(ctx, fdef, f"parameter {a!r} is bound and reassigned")
                ctx.env[a] = v
                if isinstance(v, ArrayMap) and v.kind == "state":
                    self._use_array(ctx, v)
            else:
                typ = rt_types.get(a, "real")
                typ = "int" if typ in ("int", "bool") else typ
                ctx.runtime_params.append((a, typ))
                ctx.env[a] = _Ptr(a) if typ == "ptr" else RT(a, typ)
                ctx.types[a] = typ
        ctx.params = set(argnames)
        doc = ast.get_docstring(fdef)
        body = fdef.body
        if doc is not None:
            body = body[1:]
        lines: list[str] = ["\x010\x011"]
        self._block(body, ctx, lines, 1, root=True)
        # the signature
        ret = self._ret_types(ctx)
        first = self.ctype(ret[0]) if ret else "void"
        params = []
        for arr in ctx.arrays:
            const = "" if arr.ptr in ctx.writes else "const "
            params.append(f"{const}{arr.ptr_type} *{arr.ptr}")
        for a, typ in ctx.runtime_params:
            t = ctx.types.get(a, typ)
            if t == "ptr" and a not in ctx.writes:
                t = "cptr"
            sep = "" if t in ("ptr", "cptr") else " "
            params.append(f"{self.ctype(t)}{sep}{a}")
        for i, t in enumerate(ret[1:], 1):
            params.append(f"{self.ctype(t)} *out{i}")
        # a stage written once is called from several places: let the compiler choose
        storage = "static" if py in self.generic else "static inline"
        sig = f"{storage} {first} {cname}({', '.join(params) or 'void'})"
        locals_ = {k: t for k, t in ctx.types.items()
                   if k not in {a for a, _ in ctx.runtime_params}}
        decl = []
        unused = [a for a, _ in ctx.runtime_params if a not in ctx.reads]
        for a in unused:
            decl.append(f"    (void){a};")
        # locals written but never read: the kernel computes them, C would warn
        tail = [f"    (void){k};" for k in locals_ if k not in ctx.reads]
        for k in locals_:
            if k not in ctx.reads:
                ctx.uses[k] = (0,)
        if tail:
            # before the last return, which every function with a value ends with
            if lines and lines[-1].lstrip().startswith("return"):
                lines[-1:-1] = tail
            else:
                lines += tail
        by_block: dict = {}
        for k, t in locals_.items():
            blk = ctx.uses.get(k, (0,))
            by_block.setdefault(blk[-1] if blk else 0, []).append((k, t))
        done = []
        for ln in lines:
            if ln.startswith("\x01"):
                _, bid, ind = ln.split("\x01")
                pad = "    " * int(ind)
                vs = by_block.get(int(bid), [])
                for typ in ("real", "int", "bool"):
                    names = [k for k, t in vs if t == typ]
                    if names:
                        done.append(f"{pad}{self.ctype(typ)} {', '.join(names)};")
                if bid == "0":
                    done += decl
                continue
            done.append(ln)
        decl = []
        lines = done
        bound = [f"{k} = {self._show(v)}" for k, v in sorted(bindings.items())
                 if not isinstance(v, RT)]
        head = f"{stage}"
        if doc:
            head += ": " + _c_comment(doc.strip().split("\n\n")[0])
        if bound:
            head += " [specialised for " + _c_comment(", ".join(bound)) + "]"
        head = "/* " + "\n   ".join(textwrap.wrap(head, 84)) + " */"
        text = "\n".join([head, sig, "{", *lines, "}", ""])
        cf = CFunction(name=cname, text=text, ret=ret, flops=ctx.flops, stage=stage,
                       writes=set(ctx.writes), arrays=tuple(ctx.arrays),
                       params=[(a, t) for a, t in ctx.runtime_params])
        self._spec[key] = cf
        self.functions.append(cf)
        return cf

    def _use_array(self, ctx, arr):
        if all(a.ptr != arr.ptr for a in ctx.arrays):
            ctx.arrays.append(arr)

    def _show(self, v):
        if isinstance(v, Known):
            return v.cname or repr(v.value)
        if isinstance(v, Sym):
            return v.name
        if isinstance(v, ArrayMap):
            return v.label
        if isinstance(v, RecordMap):
            return v.label
        return "?"

    def _key(self, v):
        if isinstance(v, Known):
            return ("K", v.value)
        if isinstance(v, Sym):
            return ("S", v.name)
        if isinstance(v, (ArrayMap, RecordMap, Unavailable)):
            return ("A", id(v))
        return ("?", repr(v))

    def _ret_types(self, ctx):
        if not ctx.rets:
            return ()
        n = {len(r) for r in ctx.rets}
        if len(n) != 1:
            raise TranslateError(f"{ctx.stage}: returns tuples of different lengths")
        out = []
        for i in range(n.pop()):
            ts = {r[i] for r in ctx.rets}
            out.append("real" if "real" in ts else "int")
        return tuple(out)

    # ---------------------------------------------------------------- statements
    def _comment_lines(self, ctx, node, out, ind):
        pre = ctx.comments.get("pre", {})
        for ln in list(pre):
            if ln < node.lineno and ln > getattr(ctx, "last_line", 0):
                out.append("    " * ind + f"/* {_c_comment(pre.pop(ln))} */")
        ctx.last_line = node.lineno

    def _trail(self, ctx, node):
        c = ctx.comments.get("trail", {}).get(node.lineno)
        return f" /* {_c_comment(c)} */" if c else ""

    def _block(self, stmts, ctx, out, ind, root=False):
        if not root:
            bid = ctx.nblocks
            ctx.nblocks += 1
            ctx.stack.append(bid)
            out.append(f"\x01{bid}\x01{ind}")
        ends = False
        for st in stmts:
            self._comment_lines(ctx, st, out, ind)
            n0 = len(out)
            stop = self._stmt(st, ctx, out, ind)
            self._tag_line(ctx, st, out, n0)
            if stop:
                ends = True   # the rest is unreachable (a folded branch returned)
                break
        if not root:
            ctx.stack.pop()
        return ends

    def _tag_line(self, ctx, st, out, n0):
        """The trace of one statement: its first C line ends with ``/* module.py:LINE */``,
        the Python line it is translated from (a statement folded into its branch's
        statements leaves the tags of those)."""
        tag = f"{ctx.file.rsplit('/', 1)[-1]}:{ctx.line0 + st.lineno - 1}"
        for i in range(n0, len(out)):
            ln = out[i]
            if ln.startswith("\x01") or ln.lstrip().startswith("/*"):
                continue
            if ".py:" not in ln:
                out[i] = f"{ln} /* {tag} */"
            return

    def _use(self, ctx, name):
        """Record a use of a local (its declaration goes to the innermost block that
        holds every use)."""
        cur = tuple(ctx.stack)
        old = ctx.uses.get(name)
        if old is None:
            ctx.uses[name] = cur
            return
        n = 0
        while n < min(len(old), len(cur)) and old[n] == cur[n]:
            n += 1
        ctx.uses[name] = old[:n]

    def _stmt(self, st, ctx, out, ind):
        pad = "    " * ind
        if isinstance(st, ast.Assign):
            if len(st.targets) != 1:
                self._err(ctx, st, "chained assignment")
            self._assign(st.targets[0], st.value, ctx, out, ind, st)
        elif isinstance(st, ast.AugAssign):
            op = type(st.op)
            target = st.target
            load = ast.copy_location(ast.BinOp(
                left=_as_load(target), op=st.op, right=st.value), st)
            if op not in _BINOPS:
                self._err(ctx, st, f"augmented {op.__name__}")
            self._assign(target, load, ctx, out, ind, st)
        elif isinstance(st, ast.Return):
            self._return(st, ctx, out, ind)
            return True
        elif isinstance(st, ast.If):
            return self._if(st, ctx, out, ind)
        elif isinstance(st, ast.For):
            self._for(st, ctx, out, ind)
        elif isinstance(st, ast.While):
            test = self._cond(st.test, ctx)
            if isinstance(test, Known):
                self._err(ctx, st, "a while loop with a condition known at generation")
            sub: list[str] = []
            f0 = ctx.flops
            self._block(st.body, ctx, sub, ind + 1)
            ctx.flops = f0  # a data-dependent trip count: not counted
            ctx.unbounded = True
            out.append(f"{pad}while ({_strip(test.code)}) {{")
            out += sub
            out.append(f"{pad}}}")
        elif isinstance(st, ast.Expr):
            if isinstance(st.value, ast.Constant):
                return  # a string
            v = self._expr(st.value, ctx, stmt=True)
            if isinstance(v, RT) and v.code:
                out.append(f"{pad}{_strip(v.code)};{self._trail(ctx, st)}")
        elif isinstance(st, ast.Pass):
            return
        else:
            self._err(ctx, st, f"statement {type(st).__name__}")

    def _assign(self, target, value, ctx, out, ind, st):
        if isinstance(target, ast.Tuple):
            names = target.elts
            if isinstance(value, ast.Tuple):
                if len(value.elts) != len(names):
                    self._err(ctx, st, "tuple sizes differ")
                vals = [self._expr(v, ctx) for v in value.elts]
                tmp = []
                for t, v in zip(names, vals, strict=True):
                    tmp.append((t, v))
                for t, v in tmp:
                    self._assign_value(t, v, ctx, out, ind, st)
                return
            if not isinstance(value, ast.Call):
                self._err(ctx, st, "tuple unpacking of something other than a call")
            res = self._call(value, ctx, targets=names, st=st, out=out, ind=ind)
            if isinstance(res, Known) and isinstance(res.value, tuple):
                for t, v in zip(names, res.value, strict=True):
                    self._assign_value(t, Known(v), ctx, out, ind, st)
            return
        v = self._expr(value, ctx)
        self._assign_value(target, v, ctx, out, ind, st)

    def _assign_value(self, target, v, ctx, out, ind, st):
        pad = "    " * ind
        if isinstance(target, ast.Name):
            name = target.id
            single = ctx.assigned.get(name, 0) == 1 and name not in ctx.loopvars \
                and name not in ctx.params
            if single and isinstance(v, (Known, Sym, ArrayMap, RecordMap)):
                ctx.env[name] = v
                return
            if isinstance(v, (ArrayMap, RecordMap)):
                self._err(ctx, st, f"{name!r}: an array or record bound twice")
            if name in ctx.env and not isinstance(ctx.env[name], RT):
                self._err(ctx, st, f"{name!r} is known at generation and reassigned")
            typ = self._typ(v)
            old = ctx.types.get(name)
            if old is None:
                ctx.types[name] = typ
            elif old != typ:
                if {old, typ} == {"int", "bool"}:
                    ctx.types[name] = "int"
                elif "real" in (old, typ):
                    ctx.types[name] = "real"
            ctx.env[name] = RT(name, ctx.types[name])
            self._use(ctx, name)
            out.append(f"{pad}{name} = {_strip(self._code(v, ctx, st))};"
                       f"{self._trail(ctx, st)}")
            return
        if isinstance(target, ast.Subscript):
            lv = self._lvalue(target, ctx)
            out.append(f"{pad}{lv} = {_strip(self._code(v, ctx, st))};"
                       f"{self._trail(ctx, st)}")
            return
        self._err(ctx, st, f"assignment to {type(target).__name__}")

    def _lvalue(self, node, ctx):
        arr = self._expr(node.value, ctx)
        if isinstance(arr, _Ptr):
            ctx.writes.add(arr.name)
            return f"{arr.name}[{_strip(self._index_code(node.slice, ctx))}]"
        if not isinstance(arr, ArrayMap) or arr.kind != "state":
            self._err(ctx, node, "assignment to something other than a state array")
        ctx.writes.add(arr.ptr)
        return self._element(arr, node.slice, ctx, node)

    def _return(self, st, ctx, out, ind):
        pad = "    " * ind
        if st.value is None:
            self._err(ctx, st, "a return without a value")
        elts = st.value.elts if isinstance(st.value, ast.Tuple) else [st.value]
        vals = [self._expr(e, ctx) for e in elts]
        ctx.rets.append(tuple(self._typ(v) for v in vals))
        for i, v in enumerate(vals[1:], 1):
            out.append(f"{pad}*out{i} = {_strip(self._code(v, ctx, st))};")
        out.append(f"{pad}return {_strip(self._code(vals[0], ctx, st))};"
                   f"{self._trail(ctx, st)}")

    def _if(self, st, ctx, out, ind):
        lines, is_if, ends = self._if_lines(st, ctx, ind)
        out += lines
        return ends

    def _if_lines(self, st, ctx, ind):
        """The lines of an ``if`` statement and whether they are a C ``if`` (a test
        known at generation leaves the taken branch only)."""
        pad = "    " * ind
        test = self._cond(st.test, ctx)
        if isinstance(test, Known):
            sub: list[str] = []
            ends = self._block(st.body if test.value else st.orelse, ctx, sub, ind)
            return sub, False, ends
        f0 = ctx.flops
        lines = [f"{pad}if ({_strip(test.code)}) {{"]
        ends_then = self._block(st.body, ctx, lines, ind + 1)
        ends_else = False
        f_then = ctx.flops - f0
        ctx.flops = f0
        f_else = 0
        if st.orelse:
            if len(st.orelse) == 1 and isinstance(st.orelse[0], ast.If):
                sub, is_if, ends_else = self._if_lines(st.orelse[0], ctx, ind)
                f_else = ctx.flops - f0
                ctx.flops = f0
                if is_if:
                    lines.append(f"{pad}}} else {sub[0].lstrip()}")
                    lines += sub[1:]
                    ctx.flops += max(f_then, f_else)
                    return lines, True, ends_then and ends_else
                if sub:
                    lines.append(f"{pad}}} else {{")
                    lines += [x if x.startswith("\x01") else "    " + x for x in sub]
            else:
                lines.append(f"{pad}}} else {{")
                ends_else = self._block(st.orelse, ctx, lines, ind + 1)
                f_else = ctx.flops - f0
                ctx.flops = f0
        lines.append(f"{pad}}}")
        ctx.flops += max(f_then, f_else)
        return lines, True, ends_then and ends_else

    def _for(self, st, ctx, out, ind):
        pad = "    " * ind
        if st.orelse:
            self._err(ctx, st, "for ... else")
        if not isinstance(st.target, ast.Name):
            self._err(ctx, st, "a for loop over something other than one name")
        var = st.target.id
        it = st.iter
        if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "range":
            args = [self._expr(a, ctx) for a in it.args]
            if len(args) == 1:
                args = [Known(0), args[0], Known(1)]
            elif len(args) == 2:
                args = [args[0], args[1], Known(1)]
            start, stop, step = args
            if not (isinstance(step, Known) and isinstance(step.value, int) and step.value > 0):
                self._err(ctx, st, "range with a step that is not a positive constant")
            trips = None
            if isinstance(start, Known) and isinstance(stop, Known):
                trips = max(0, -(-(stop.value - start.value) // step.value))
                if trips == 0:
                    return
            elif not (isinstance(stop, Known) or isinstance(stop, Sym)):
                ctx.unbounded = True
            ctx.loopvars.add(var)
            ctx.types[var] = "int"
            ctx.reads.add(var)
            self._use(ctx, var)
            ctx.env[var] = RT(var, "int")
            inc = f"++{var}" if step.value == 1 else f"{var} += {step.value}"
            sub: list[str] = []
            f0 = ctx.flops
            self._block(st.body, ctx, sub, ind + 1)
            body_f = ctx.flops - f0
            ctx.flops = f0 + body_f * (trips if trips is not None else 1)
            out.append(f"{pad}for ({var} = {_strip(self._code(start, ctx, st))}; "
                       f"{var} < {_strip(self._code(stop, ctx, st))}; {inc}) {{")
            out += sub
            out.append(f"{pad}}}")
            return
        arr = self._expr(it, ctx)
        if isinstance(arr, ArrayMap):
            # for c in par: an index over the whole array, c = par[i_c] in the body
            idx = f"i_{var}"
            ctx.loopvars.add(idx)
            ctx.types[idx] = "int"
            ctx.reads.add(idx)
            self._use(ctx, idx)
            ctx.env[idx] = RT(idx, "int")
            first = ast.copy_location(ast.Assign(
                targets=[ast.Name(id=var, ctx=ast.Store())],
                value=ast.Subscript(value=it, slice=ast.Name(id=idx, ctx=ast.Load()),
                                    ctx=ast.Load())), st)
            sub = []
            f0 = ctx.flops
            self._block([first, *st.body], ctx, sub, ind + 1)
            ctx.flops = f0 + (ctx.flops - f0) * arr.length
            out.append(f"{pad}for ({idx} = 0; {idx} < {arr.length}; ++{idx}) {{")
            out += sub
            out.append(f"{pad}}}")
            return
        self._err(ctx, st, "a for loop over something other than range() or an array")

    # ---------------------------------------------------------------- expressions
    def _typ(self, v):
        if isinstance(v, RT):
            return v.typ
        if isinstance(v, Sym):
            return "real"
        if isinstance(v, Known):
            if isinstance(v.value, bool):
                return "bool"
            if isinstance(v.value, int):
                return "int"
            if isinstance(v.value, float):
                return "real"
        raise TranslateError(f"no C type for {v!r}")

    def _code(self, v, ctx, node) -> str:
        if isinstance(v, RT):
            return v.code
        if isinstance(v, Sym):
            if v.name not in self.constants:
                self.constants[v.name] = (v.value, v.what)
            return v.name
        if isinstance(v, Known):
            if v.cname:
                if v.cname in self.enum_names:
                    self.enum_defines[v.cname] = self.enum_names[v.cname]
                return v.cname
            if isinstance(v.value, bool):
                return "1" if v.value else "0"
            if isinstance(v.value, int):
                return str(v.value)
            if isinstance(v.value, float):
                return c_literal(v.value, self.real)
        self._err(ctx, node, f"{self._show(v)} has no C value here")

    def _cond(self, node, ctx):
        v = self._expr(node, ctx)
        if isinstance(v, Known):
            return Known(bool(v.value))
        if isinstance(v, Sym):
            return Known(v.value != 0.0)
        if isinstance(v, RT):
            return v
        self._err(ctx, node, "a condition on an array or record")

    def _value(self, v):
        """The number of a known value or a named constant (for folding comparisons)."""
        if isinstance(v, Known) and isinstance(v.value, (int, float, bool)):
            return v.value
        if isinstance(v, Sym):
            return float(np.float32(v.value)) if self.real == "float" else v.value
        return None

    def _expr(self, node, ctx, stmt=False):
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool):
                return Known(node.value)
            if isinstance(node.value, int):
                return Known(node.value)
            if isinstance(node.value, float):
                return Known(node.value)
            self._err(ctx, node, f"constant {node.value!r}")
        if isinstance(node, ast.Name):
            return self._name(node, ctx)
        if isinstance(node, ast.Attribute):
            base = self._expr(node.value, ctx)
            if isinstance(base, RecordMap):
                try:
                    return base.get(node.attr)
                except AttributeError:
                    self._err(ctx, node, f"{base.label} has no field {node.attr!r}")
            if isinstance(base, _Mod):
                return _Builtin(f"{base.name}.{node.attr}")
            if isinstance(base, _Enum):
                member = getattr(base.cls, node.attr, None)
                if not isinstance(member, base.cls):
                    self._err(ctx, node, f"{base.cls.__name__} has no member {node.attr!r}")
                return self._enum_member(member)
            if isinstance(base, _Slots):
                if node.attr not in base.value._fields:
                    self._err(ctx, node, f"{base.name} has no field {node.attr!r}")
                return Known(int(getattr(base.value, node.attr)))
            if isinstance(base, ArrayMap) and node.attr == "shape":
                return Known((base.length,))
            self._err(ctx, node, f"attribute {node.attr!r}")
        if isinstance(node, ast.BinOp):
            return self._binop(node, ctx)
        if isinstance(node, ast.UnaryOp):
            v = self._expr(node.operand, ctx)
            if isinstance(node.op, ast.Not):
                c = self._cond(node.operand, ctx) if not isinstance(v, RT) else v
                if isinstance(c, Known):
                    return Known(not c.value)
                return RT(f"(!{_wrap(c.code)})", "bool")
            if isinstance(node.op, ast.USub):
                if isinstance(v, Known) and isinstance(v.value, (int, float)) \
                        and not isinstance(v.value, bool):
                    return Known(-v.value)
                return RT(f"(-{_wrap(self._code(v, ctx, node))})", self._typ(v))
            if isinstance(node.op, ast.UAdd):
                return v
            self._err(ctx, node, f"unary {type(node.op).__name__}")
        if isinstance(node, ast.BoolOp):
            return self._boolop(node, ctx)
        if isinstance(node, ast.Compare):
            return self._compare(node, ctx)
        if isinstance(node, ast.IfExp):
            test = self._cond(node.test, ctx)
            if isinstance(test, Known):
                return self._expr(node.body if test.value else node.orelse, ctx)
            f0 = ctx.flops
            a = self._expr(node.body, ctx)
            fa = ctx.flops - f0
            ctx.flops = f0
            b = self._expr(node.orelse, ctx)
            fb = ctx.flops - f0
            ctx.flops = f0 + max(fa, fb)
            typ = "real" if "real" in (self._typ(a), self._typ(b)) else "int"
            return RT(f"({_strip(test.code)} ? {_strip(self._code(a, ctx, node))} : "
                      f"{_strip(self._code(b, ctx, node))})", typ)
        if isinstance(node, ast.Subscript):
            base = self._expr(node.value, ctx)
            if isinstance(base, ArrayMap):
                return self._read(base, node, ctx)
            if isinstance(base, _Ptr):
                return RT(f"{base.name}[{_strip(self._index_code(node.slice, ctx))}]",
                          "real")
            if isinstance(base, Known) and isinstance(base.value, tuple):
                i = self._expr(node.slice, ctx)
                if not isinstance(i, Known):
                    self._err(ctx, node, "a tuple indexed at run time")
                return self._konst(base.value[i.value], ctx, node,
                                   getattr(base, "cname", None), i.value,
                                   getattr(base, "what", ""))
            self._err(ctx, node, "indexing of something other than an array")
        if isinstance(node, ast.Call):
            return self._call(node, ctx, stmt=stmt)
        self._err(ctx, node, f"expression {type(node).__name__}")

    def _enum_member(self, m) -> Known:
        """An enum member: its value, spelled by the caller's ``known_ints``
        (``"Fault.STATE"``) or ``NNBC_<ENUM>_<MEMBER>`` (a ``#define`` of the output when
        the C reads it at run time; a comparison with it is folded when both sides are
        known)."""
        key = f"{type(m).__name__}.{m.name}"
        cname = self.known_ints.get(key)
        if cname is None:
            cname = f"{self.prefix.upper()}_{type(m).__name__.upper()}_{m.name}"
            self.enum_names[cname] = (int(m), f"{type(m).__module__}.{key}")
        return Known(int(m), cname)

    def _konst(self, v, ctx, node, base_name=None, index=None, what=""):
        if isinstance(v, (bool, np.bool_)):
            return Known(bool(v))
        if isinstance(v, (int, np.integer)):
            return Known(int(v))
        if isinstance(v, float):
            if base_name is None:
                return Known(v)
            return Sym(f"{base_name}{index}", v, f"{what}[{index}]")
        if isinstance(v, tuple):
            return Known(v)
        self._err(ctx, node, f"constant {v!r}")

    def _name(self, node, ctx):
        name = node.id
        if name in ctx.env:
            v = ctx.env[name]
            if isinstance(v, (RT, _Ptr)):
                ctx.reads.add(name)
                if isinstance(v, RT):
                    self._use(ctx, name)
            if isinstance(v, Unavailable):
                self._err(ctx, node, f"reads {name!r}: {v.why}")
            return v
        g = ctx.globals
        if name in g:
            v = g[name]
            mod = getattr(ctx.fn, "__module__", "") or ""
            if isinstance(v, (bool, np.bool_)):
                return Known(bool(v))
            if isinstance(v, (int, np.integer)):
                return Known(int(v), self.known_ints.get(name))
            if isinstance(v, float):
                short = mod.rsplit(".", 1)[-1].upper()
                s = Sym(f"NNBC_{short}_{name.lstrip('_').upper()}", v)
                if s.name not in self.constants:
                    self.constants[s.name] = (v, f"{mod}.{name}")
                return s
            if isinstance(v, type) and issubclass(v, enum.IntEnum):
                return _Enum(v)
            if isinstance(v, enum.IntEnum):
                return self._enum_member(v)
            if isinstance(v, tuple) and hasattr(v, "_fields") \
                    and all(isinstance(x, int) for x in v):
                return _Slots(v, name)
            if isinstance(v, tuple):
                short = mod.rsplit(".", 1)[-1].upper()
                k = _KnownTuple(v, f"NNBC_{short}_{name.lstrip('_').upper()}_", f"{mod}.{name}")
                return k
            if _is_stage(v):
                return v
            if v is math:
                return _Mod("math")
            if v is np:
                return _Mod("np")
            self._err(ctx, node, f"global {name!r} ({type(v).__name__})")
        if name in ("min", "max", "abs", "int", "float", "range", "bool"):
            return _Builtin(name)
        self._err(ctx, node, f"unknown name {name!r}")

    def _binop(self, node, ctx):
        op = type(node.op)
        a = self._expr(node.left, ctx)
        b = self._expr(node.right, ctx)
        if op not in _BINOPS:
            self._err(ctx, node, f"operator {op.__name__}")
        ka, kb = isinstance(a, Known), isinstance(b, Known)
        if ka and kb and op in _PYBIN and isinstance(a.value, int) and \
                isinstance(b.value, int):
            return Known(_PYBIN[op](a.value, b.value))
        ta, tb = self._typ(a), self._typ(b)
        if op is ast.Pow:
            self._err(ctx, node, "power")
        if "real" in (ta, tb):
            if op in (ast.Mod, ast.FloorDiv, ast.BitAnd, ast.BitOr):
                self._err(ctx, node, f"{op.__name__} of a float")
            # a product of two constants is folded by the compiler: not a run-time flop
            if not (_constish(a) and _constish(b)):
                ctx.flops += 1
            typ = "real"
        else:
            if op is ast.Div:
                self._err(ctx, node, "true division of two integers")
            typ = "int"
        ca = self._code(a, ctx, node)
        cb = self._code(b, ctx, node)
        return RT(f"({ca} {_BINOPS[op]} {cb})", typ)

    def _boolop(self, node, ctx):
        is_and = isinstance(node.op, ast.And)
        parts = []
        for v in node.values:
            c = self._cond(v, ctx)
            if isinstance(c, Known):
                if c.value != is_and:      # False in and, True in or: decides
                    if not parts:
                        return Known(c.value)
                    parts.append("1" if c.value else "0")
                    break
                continue                   # True in and / False in or: drop
            parts.append(_strip(c.code) if len(node.values) == 1 else c.code)
        if not parts:
            return Known(is_and)
        if len(parts) == 1:
            return RT(parts[0], "bool")
        return RT("(" + (" && " if is_and else " || ").join(parts) + ")", "bool")

    def _compare(self, node, ctx):
        terms = [self._expr(node.left, ctx)] + [self._expr(c, ctx) for c in node.comparators]
        out = []
        for i, op in enumerate(node.ops):
            a, b = terms[i], terms[i + 1]
            t = type(op)
            if t not in _CMPOPS:
                self._err(ctx, node, f"comparison {t.__name__}")
            va, vb = self._value(a), self._value(b)
            if va is not None and vb is not None:
                if not _PYCMP[t](va, vb):
                    return Known(False)
                continue
            out.append(f"({self._code(a, ctx, node)} {_CMPOPS[t]} {self._code(b, ctx, node)})")
        if not out:
            return Known(True)
        if len(out) == 1:
            return RT(out[0], "bool")
        return RT("(" + " && ".join(out) + ")", "bool")

    # ---------------------------------------------------------------- arrays
    def _index_code(self, node, ctx):
        v = self._expr(node, ctx)
        if self._typ(v) not in ("int", "bool"):
            self._err(ctx, node, "an index that is not an integer")
        return self._code(v, ctx, node)

    def _affine(self, node, ctx):
        """``(constant, run-time part or None)`` of an index expression."""
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
            ca, da = self._affine(node.left, ctx)
            cb, db = self._affine(node.right, ctx)
            if isinstance(node.op, ast.Sub):
                if db is not None:
                    v = self._expr(node, ctx)
                    return 0, v.code
                return ca - cb, da
            parts = [d for d in (da, db) if d is not None]
            return ca + cb, (" + ".join(parts) if parts else None)
        v = self._expr(node, ctx)
        if isinstance(v, Known) and isinstance(v.value, int):
            return v.value, None
        if isinstance(v, RT) and v.typ in ("int", "bool"):
            return 0, v.code
        self._err(ctx, node, "an index that is not an integer")

    def _element(self, arr, index_node, ctx, node, dyn=None):
        if dyn is not None:
            c, d = 0, dyn.code
        else:
            c, d = self._affine(index_node, ctx)
        try:
            r = arr.region(c)
        except KeyError:
            self._err(ctx, node, f"index {c} is in no named region of {arr.label}")
        rel = c - r.start
        if r.scalar:
            if d is not None:
                self._err(ctx, node, f"{arr.label}: the scalar {r.name} indexed at run time")
            return arr.cname(r)
        idx = d if d is not None else ""
        if rel:
            idx = f"{idx} + {rel}" if idx else str(rel)
        return f"{arr.cname(r)}[{idx or 0}]"

    def _read(self, arr, node, ctx):
        if arr.kind == "const":
            c, d = self._affine(node.slice, ctx)
            try:
                r = arr.region(c)
            except KeyError:
                self._err(ctx, node, f"index {c} is in no named region of {arr.label}")
            if r.scalar and d is None:
                v = float(arr.values[c]) if arr.values is not None else 0.0
                name = arr.cname(r)
                if name not in self.constants:
                    self.constants[name] = (v, r.what)
                return Sym(name, v)
            name = arr.cname(r)
            if name not in self.tables:
                self.tables[name] = (arr.values[r.start:r.start + r.size], r.what)
            rel = c - r.start
            idx = d or ""
            if rel:
                idx = f"{idx} + {rel}" if idx else str(rel)
            return RT(f"{name}[{idx or 0}]", "real")
        return RT(self._element(arr, node.slice, ctx, node), "real")

    # ---------------------------------------------------------------- calls
    def _call(self, node, ctx, targets=None, st=None, out=None, ind=0, stmt=False):
        f = self._expr(node.func, ctx)
        if node.keywords:
            self._err(ctx, node, "keyword arguments")
        if isinstance(f, _Builtin):
            if targets is not None:
                self._err(ctx, node, f"{f.name} returns one value")
            return self._builtin(f.name, node, ctx)
        if not _is_stage(f):
            self._err(ctx, node, "a call of something other than a stage")
        args = [self._expr(a, ctx) for a in node.args]
        py = _pyfunc(f)
        # all arguments known integers: evaluate now (offsets)
        if args and all(isinstance(a, Known) for a in args):
            try:
                res = py(*[a.value for a in args])
            except Exception as exc:  # noqa: BLE001
                self._err(ctx, node, f"{py.__name__} at generation time: {exc}")
            if (isinstance(res, tuple) and all(isinstance(x, (int, bool)) for x in res)) \
                    or isinstance(res, (int, bool)):
                if out is not None:
                    # the trace of a stage that leaves no C: its value, known now
                    vals = ", ".join(str(a.value) for a in args)
                    out.append("    " * ind + f"/* {py.__module__}.{py.__qualname__}({vals}) = "
                               f"{res}: evaluated at generation */")
                return Known(res)
        sig = inspect.signature(py)
        pnames = list(sig.parameters)
        if len(pnames) != len(args):
            self._err(ctx, node, f"{py.__name__}: {len(args)} arguments for "
                                 f"{len(pnames)} parameters")
        if py in self.generic:
            return self._generic_call(f, py, pnames, args, node, ctx, targets, out, ind,
                                      st, stmt)
        bind = {}
        rt = []
        for pn, a in zip(pnames, args, strict=True):
            if isinstance(a, (Known, ArrayMap, RecordMap)):
                bind[pn] = a
            else:
                rt.append((pn, a))
        cf = self._specialise(f, bind, {pn: self._typ(a) for pn, a in rt})
        for arr in cf.arrays:
            self._use_array(ctx, arr)
        ctx.writes |= cf.writes
        ctx.flops += cf.flops
        cargs = [a.ptr for a in cf.arrays]
        rtmap = dict(rt)
        for pn, _t in cf.params:
            if pn in bind:   # bound, but reassigned inside: passed by value
                cargs.append(_strip(self._code(bind[pn], ctx, node)))
            else:
                cargs.append(_strip(self._code(rtmap[pn], ctx, node)))
        n_ret = len(cf.ret)
        if targets is not None:
            if len(targets) != n_ret:
                self._err(ctx, node, f"{py.__name__} returns {n_ret} values, "
                                     f"{len(targets)} unpacked")
            names = []
            for t, typ in zip(targets, cf.ret, strict=True):
                if not isinstance(t, ast.Name):
                    self._err(ctx, node, "a tuple target that is not a name")
                if t.id in ctx.env and not isinstance(ctx.env[t.id], RT):
                    self._err(ctx, node, f"{t.id!r} is known at generation and reassigned")
                old = ctx.types.get(t.id)
                if old is not None and old != typ and not (old == "bool" and typ == "int"):
                    self._err(ctx, node, f"{t.id!r} changes type ({old} -> {typ})")
                ctx.types[t.id] = typ if old is None else old
                ctx.env[t.id] = RT(t.id, ctx.types[t.id])
                self._use(ctx, t.id)
                names.append(t.id)
            call = f"{cf.name}({', '.join(cargs + ['&' + n for n in names[1:]])})"
            out.append(f"{'    ' * ind}{names[0]} = {call};{self._trail(ctx, st)}")
            return None
        if n_ret > 1:
            self._err(ctx, node, f"{py.__name__} returns a tuple: unpack it")
        code = f"{cf.name}({', '.join(cargs)})"
        if n_ret == 0:
            if not stmt:
                self._err(ctx, node, f"{py.__name__} returns nothing")
            return RT(code, "int")
        return RT(code, cf.ret[0])

    def _generic_call(self, f, py, pnames, args, node, ctx, targets, out, ind, st, stmt):
        """A call of a stage written once (:attr:`generic`): each array argument is
        passed as a pointer to its region, with its offset (``x[ox + j]``: the
        parameter ``ox``) relative to the region's start."""
        _, _, _, fdef, _ = _parsed(py)
        offsets = {}
        for sub in ast.walk(fdef):
            if isinstance(sub, ast.Subscript) and isinstance(sub.value, ast.Name):
                for n in ast.walk(sub.slice):
                    if isinstance(n, ast.Name) and n.id in pnames and n.id != sub.value.id:
                        offsets.setdefault(sub.value.id, n.id)
                        break
        vals = dict(zip(pnames, args, strict=True))
        rt, types, writes_from = [], {}, {}
        for pn in pnames:
            a = vals[pn]
            if isinstance(a, ArrayMap):
                off = offsets.get(pn)
                c = vals[off].value if off and isinstance(vals[off], Known) else 0
                try:
                    r = a.region(c)
                except KeyError:
                    self._err(ctx, node, f"offset {c} is in no named region of {a.label}")
                if r.scalar:
                    self._err(ctx, node, f"{a.label}: a pointer to the scalar {r.name}")
                if a.kind == "const":
                    name = a.cname(r)
                    if name not in self.tables:
                        self.tables[name] = (a.values[r.start:r.start + r.size], r.what)
                else:
                    self._use_array(ctx, a)
                rt.append((pn, RT(a.cname(r), "ptr")))
                types[pn] = "ptr"
                writes_from[pn] = a
                if off:
                    vals[off] = Known(c - r.start)
            elif isinstance(a, (RecordMap, Unavailable)):
                self._err(ctx, node, f"{py.__name__} is written once: no records")
        for pn in pnames:
            if pn in types:
                continue
            a = vals[pn]
            if isinstance(a, Known):
                a = RT(self._code(a, ctx, node), "int" if self._typ(a) != "real" else "real")
            rt.append((pn, a))
            types[pn] = self._typ(a)
        order = {pn: i for i, pn in enumerate(pnames)}
        rt.sort(key=lambda x: order[x[0]])
        cf = self._specialise(f, {}, types)
        for pn, a in writes_from.items():
            if pn in cf.writes and a.kind == "state":
                ctx.writes.add(a.ptr)
        # flops: those of the call's own trip counts (a scratch specialisation)
        scratch = Translator(self.real, self.known_ints, self.prefix)
        known = {pn: v for pn, v in zip(pnames, args, strict=True)
                 if isinstance(v, (Known, ArrayMap))}
        ctx.flops += scratch._specialise(f, known, {pn: self._typ(v) for pn, v in
                                                   zip(pnames, args, strict=True)
                                                   if pn not in known}).flops
        rtmap = dict(rt)
        cargs = [_strip(self._code(rtmap[pn], ctx, node)) for pn, _ in cf.params]
        if targets is not None or len(cf.ret) > 1:
            self._err(ctx, node, f"{py.__name__} is written once: one return value only")
        code = f"{cf.name}({', '.join(cargs)})"
        return RT(code, cf.ret[0] if cf.ret else "int")

    def _builtin(self, name, node, ctx):
        args = [self._expr(a, ctx) for a in node.args]
        f = "f" if self.real == "float" else ""

        def code(i):
            return _strip(self._code(args[i], ctx, node))

        if name in ("min", "max"):
            if len(args) != 2:
                self._err(ctx, node, f"{name} of {len(args)} arguments")
            if all(isinstance(a, Known) for a in args):
                return Known((min if name == "min" else max)(args[0].value, args[1].value))
            if "real" not in (self._typ(args[0]), self._typ(args[1])):
                self._err(ctx, node, f"{name} of integers")
            self.helpers.add(name)
            return RT(f"{self.prefix}_{name}({code(0)}, {code(1)})", "real")
        if name == "abs":
            return RT(f"fabs{f}({code(0)})", "real")
        if name == "int":
            return RT(f"((int)({code(0)}))", "int")
        if name == "float":
            return RT(f"(({self.real_name})({code(0)}))", "real")
        if name in ("math.tanh", "math.exp", "math.sqrt", "np.floor", "math.floor",
                    "np.sqrt", "np.exp", "np.tanh"):
            fn = name.split(".")[1]
            ctx.flops += 1
            if fn in ("tanh", "exp"):
                self.libm.add(fn + f)
            if fn == "sqrt":
                self.libm.add("sqrt" + f)
            return RT(f"{fn}{f}({code(0)})", "real")
        if name == "math.copysign":
            return RT(f"copysign{f}({code(0)}, {code(1)})", "real")
        if name in ("math.isfinite", "np.isfinite"):
            return RT(f"isfinite({code(0)})", "bool")
        if name in ("math.isnan", "np.isnan"):
            return RT(f"isnan({code(0)})", "bool")
        self._err(ctx, node, f"function {name}")


class _KnownTuple(Known):
    pass


def _known_tuple_init(self, value, cname, what):
    object.__setattr__(self, "value", value)
    object.__setattr__(self, "cname", cname)
    object.__setattr__(self, "what", what)


_KnownTuple.__init__ = _known_tuple_init


def _constish(v) -> bool:
    if isinstance(v, (Sym, Known)):
        return True
    return isinstance(v, RT) and _is_literal(v.code)


def _is_literal(code: str) -> bool:
    c = code.strip("()-")
    try:
        float(c.rstrip("f")) if not c.startswith("0x") else float.fromhex(c.rstrip("f"))
        return True
    except ValueError:
        return False


def _wrap(code: str) -> str:
    return code


def _strip(code: str) -> str:
    """``code`` without its outermost parentheses (statement level)."""
    if code.startswith("(") and code.endswith(")"):
        depth = 0
        for i, ch in enumerate(code):
            depth += ch == "("
            depth -= ch == ")"
            if depth == 0 and i < len(code) - 1:
                return code
        inner = code[1:-1]
        if inner.startswith("-") or inner.startswith("!"):
            return code  # keep (-x) and (!x) whole: they may be a literal
        return inner
    return code


def _as_load(node):
    n = ast.parse(ast.unparse(node), mode="eval").body
    return ast.copy_location(n, node)


def _c_comment(text: str) -> str:
    return " ".join(str(text).replace("*/", "* /").replace("/*", "/ *").split())


def _assign_counts(fdef) -> dict:
    counts: dict = {}

    def add(t, k=1):
        if isinstance(t, ast.Name):
            counts[t.id] = counts.get(t.id, 0) + k
        elif isinstance(t, ast.Tuple):
            for e in t.elts:
                add(e, k)

    for node in ast.walk(fdef):
        if isinstance(node, ast.Assign):
            for t in node.targets:
                add(t)
        elif isinstance(node, ast.AugAssign):
            add(node.target, 2)
        elif isinstance(node, ast.For):
            add(node.target, 2)
    # an assignment inside a loop or a branch counts as many
    for node in ast.walk(fdef):
        if isinstance(node, (ast.For, ast.While, ast.If)):
            for sub in ast.walk(node):
                if sub is node:
                    continue
                if isinstance(sub, ast.Assign):
                    for t in sub.targets:
                        add(t)
    return counts


def _comments(src: str) -> dict:
    """The comments of a function's source: ``pre`` (whole-line comments, by line) and
    ``trail`` (after code on the same line), 1-based lines of ``src``."""
    pre, trail = {}, {}
    code_lines = set()
    try:
        toks = list(tokenize.generate_tokens(io.StringIO(src).readline))
    except tokenize.TokenError:
        return {"pre": pre, "trail": trail}
    for t in toks:
        if t.type not in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT,
                          tokenize.DEDENT, tokenize.ENDMARKER):
            code_lines.add(t.start[0])
    for t in toks:
        if t.type == tokenize.COMMENT:
            text = t.string.lstrip("#").strip()
            if text.startswith("noqa") or text.startswith("type:"):
                continue
            if t.start[0] in code_lines:
                trail[t.start[0]] = text
            else:
                pre[t.start[0]] = text
    return {"pre": pre, "trail": trail}
