"""ADAMS/Solver dataset (ADM) files: parse statements, address values, edit, write back.

An ADM file (thesis §3.3, §4.2) is a title line followed by statements. A statement starts with
its type and, for most types, ``/id`` (``SPLINE/272``, ``PART/12``); its arguments are separated
by commas and a statement continues on lines whose first non-blank character is a comma
(thesis Fig. 4.3). ``!`` starts a comment; ADAMS/View writes a comment
``!adams_view_name='model.subsystem.element'`` before each statement it generated, naming the
element as the GUI shows it. Arguments are ``KEY = v1, v2, ...`` (values may continue on the next
lines) or bare conditional keywords such as ``LINEAR_EXTRAPOLATE``.

Addresses (the part after ``adm:`` in a study target)::

    rear_suspension_stochastic.ns1_ride_spring.spline:Y      # by view name
    SPLINE/272:Y                                              # by statement and id
    SPRINGDAMPER/5:K                                          # a scalar
    SPLINE/272:Y[3]                                           # one element of a list

Editing replaces only the text of the values that change: every other byte of the file,
including the lines of the edited statement that hold unchanged values, is kept. An edited line
that would exceed the solver's line length (:data:`MAX_LINE`) is broken at argument commas into
continuation lines, which is how ADAMS itself continues statements.

Line length: we assume ADAMS/Solver reads at most 80 columns per line. The Adams Solver
(FORTRAN) reference states for the FILE command that "the COMMAND argument and value can be at
most eighty characters long" (MSC Adams Solver help, FILE command); we apply the same 80-column
limit to every line we write into a dataset, which also matches the ADAMS/View-written lines
of thesis Fig. 4.3. It is configurable (``max_line``) for solvers that allow more.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SpecError
from .numbers import NUMBER_RE, format_number, parse_number
from .textfile import LineFile

#: assumed ADAMS/Solver line-length limit [columns] (see the module docstring for the source)
MAX_LINE = 80

_VIEW_RE = re.compile(r"^\s*!\s*adams_view_name\s*=\s*(['\"])(.*?)\1", re.IGNORECASE)
_HEAD_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*(?:/\s*(.*))?$", re.DOTALL)
_KEYVAL_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*)$", re.DOTALL)
_IDENT_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_ADDR_RE = re.compile(r"^(?P<element>.+?):(?P<key>[A-Za-z_][A-Za-z0-9_]*)(?:\[(?P<index>-?\d+)\])?$")
_ELEMENT_ID_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*/\s*(\d+)$")
_DEG_NUMBER_RE = re.compile(r"^(?P<num>[+-]?(?:\d+\.?\d*|\.\d+)(?:[Ee][+-]?\d+)?)(?P<deg>[Dd])$")
_FORBIDDEN_IN_STRING = set("!;,&")


@dataclass
class Token:
    """One value in the file: line index (0-based), column span [start, end), its text."""

    line: int
    start: int
    end: int
    text: str

    @property
    def number(self) -> float | None:
        """Numeric value (without a trailing degree marker ``D``), or ``None``."""
        m = _DEG_NUMBER_RE.match(self.text)
        if m:
            return float(m.group("num"))
        return parse_number(self.text)

    @property
    def degrees(self) -> bool:
        """True for ADAMS angle values written with a ``D`` suffix (``90D`` = 90 degrees)."""
        return bool(_DEG_NUMBER_RE.match(self.text))


@dataclass
class Argument:
    keyword: str  # as written in the file
    values: list[Token] = field(default_factory=list)
    flag: bool = False  # a conditional argument (bare keyword)
    expression: bool = False  # a value that spans lines or is not a plain list (FUNCTION = ...)


@dataclass
class Statement:
    """One dataset statement: ``kind``/``id``, its ADAMS/View name and arguments."""

    kind: str
    id: int | None
    view_name: str | None
    first_line: int
    last_line: int
    arguments: list[Argument] = field(default_factory=list)

    @property
    def label(self) -> str:
        return f"{self.kind.upper()}/{self.id}" if self.id is not None else self.kind.upper()

    def argument(self, keyword: str) -> Argument | None:
        """The argument ``keyword`` (case-insensitive; an abbreviation in the file is accepted)."""
        want = keyword.upper()
        exact = [a for a in self.arguments if a.keyword.upper() == want]
        if exact:
            return exact[0]
        abbrev = [a for a in self.arguments if len(a.keyword) >= 3 and want.startswith(a.keyword.upper())]
        return abbrev[0] if len(abbrev) == 1 else None


def _code_end(line: str) -> int:
    """Index where the comment (``!`` outside quotes) starts, or ``len(line)``."""
    quote = ""
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch == "!":
            return i
    return len(line)


def _top_level_commas(line: str, start: int, stop: int, depth: int, clamp: bool) -> tuple[list[int], int]:
    """Positions of the commas of ``line[start:stop]`` outside quotes and parentheses, starting at
    parenthesis ``depth``; and the depth at ``stop``. ``clamp``: a ``)`` with none open leaves the
    depth at 0 (else it goes below 0, and the commas after it are not at the top level)."""
    commas: list[int] = []
    quote = ""
    for i in range(start, stop):
        ch = line[i]
        if quote:
            if ch == quote:
                quote = ""
            continue
        if ch in "'\"":
            quote = ch
        elif ch == "(":
            depth += 1
        elif ch == ")":
            depth = max(0, depth - 1) if clamp else depth - 1
        elif ch == "," and depth == 0:
            commas.append(i)
    return commas, depth


def _split_items(line: str, start: int, stop: int, depth: int) -> tuple[list[tuple[int, int]], int, bool]:
    """Top-level comma-separated spans of ``line[start:stop]`` (stripped, non-empty).

    Returns (spans, depth at the end, whether the first span continues an open item).
    """
    spans: list[tuple[int, int]] = []
    cont = depth > 0
    item_start = start
    commas, depth = _top_level_commas(line, start, stop, depth, clamp=True)
    for i in commas:
        spans.append((item_start, i))
        item_start = i + 1
    spans.append((item_start, stop))
    out = []
    for k, (a, b) in enumerate(spans):
        seg = line[a:b]
        lead = len(seg) - len(seg.lstrip())
        trail = len(seg.rstrip())
        if seg.strip():
            out.append((a + lead, a + trail))
        elif k == 0:
            cont = False  # an empty span before a comma closes nothing open
    return out, depth, cont and bool(out)


class AdmDeck(LineFile):
    """A parsed ADM file, editable in place.

    ``AdmDeck(text)`` or ``AdmDeck.read(path)``; ``get(address)``, ``set(address, value)``,
    ``scale(address, factor)``, ``apply({address: value, ...})`` (many edits at once);
    ``text`` / ``write(path)``.
    """

    kind = "ADM"

    def __init__(self, text: str, file: str | Path | None = None, max_line: int = MAX_LINE,
                 digits: int | None = None, title_line: bool = True):
        self.file = str(file) if file is not None else "<adm>"
        self.max_line = int(max_line)
        self.digits = digits
        self.title_line = title_line
        self._set_text(text)

    # -- text ---------------------------------------------------------------------------------
    def _set_text(self, text: str) -> None:
        self._split(text)
        self._parse()

    # -- parsing ------------------------------------------------------------------------------
    def _parse(self) -> None:
        self.statements: list[Statement] = []
        self._by_label: dict[tuple[str, int], Statement] = {}
        self._by_view: dict[str, list[Statement]] = {}
        pending_view: str | None = None
        current: Statement | None = None
        depth = 0
        open_item: list[tuple[int, int, int]] | None = None  # fragments of an item spanning lines
        first = 1 if (self.title_line and self.lines) else 0
        for i in range(first, len(self.lines)):
            line = self.lines[i]
            m = _VIEW_RE.match(line)
            if m:
                pending_view = m.group(2).strip()
                continue
            ce = _code_end(line)
            code = line[:ce]
            if not code.strip():
                continue
            stripped = code.lstrip()
            if stripped.startswith(",") or (current is not None and depth > 0):
                if current is None:
                    raise SpecError(self.file, f"line {i + 1}", "a statement before this continuation line", line)
                current.last_line = i
                depth, open_item = self._items(current, i, len(code) - len(stripped), ce, depth, open_item)
                continue
            # a new statement
            if open_item:
                self._close_item(current, open_item)
            open_item = None
            depth = 0
            col = len(code) - len(stripped)
            spans, depth_after, _ = _split_items(line, col, ce, 0)
            head_a, head_b = spans[0]
            hm = _HEAD_RE.match(line[head_a:head_b])
            if not hm:
                raise SpecError(self.file, f"line {i + 1}", "a statement such as 'SPLINE/272' or a comment", line)
            kind = hm.group(1)
            rest = hm.group(2)
            sid = None
            rest_span = None
            if rest is not None:
                rest_start = head_a + line[head_a:head_b].index("/") + 1
                rs = line[rest_start:head_b]
                rest_start += len(rs) - len(rs.lstrip())
                if rs.strip().isdigit():
                    sid = int(rs.strip())
                elif rs.strip():
                    rest_span = (rest_start, head_b)
            current = Statement(kind, sid, pending_view, i, i)
            pending_view = None
            self.statements.append(current)
            if sid is not None:
                self._by_label.setdefault((kind.upper(), sid), current)
            if current.view_name:
                self._by_view.setdefault(current.view_name.lstrip("."), []).append(current)
            item_spans = ([rest_span] if rest_span else []) + spans[1:]
            open_item = None
            depth = 0
            for k, (a, b) in enumerate(item_spans):
                last = k == len(item_spans) - 1
                if last and depth_after > 0:
                    open_item = [(i, a, b)]
                else:
                    self._add_item(current, [(i, a, b)])
            depth = depth_after
        if open_item and current is not None:
            self._close_item(current, open_item)

    def _items(self, st: Statement, i: int, col: int, ce: int, depth: int, open_item):
        line = self.lines[i]
        spans, depth_after, cont = _split_items(line, col, ce, depth)
        for k, (a, b) in enumerate(spans):
            last = k == len(spans) - 1
            if k == 0 and cont and open_item is not None:
                open_item.append((i, a, b))
                if not (last and depth_after > 0):
                    self._close_item(st, open_item)
                    open_item = None
                continue
            if open_item is not None:
                self._close_item(st, open_item)
                open_item = None
            if last and depth_after > 0:
                open_item = [(i, a, b)]
            else:
                self._add_item(st, [(i, a, b)])
        return depth_after, open_item

    def _close_item(self, st, fragments):
        self._add_item(st, fragments)

    def _add_item(self, st: Statement, fragments: list[tuple[int, int, int]]) -> None:
        li, a, b = fragments[0]
        text = self.lines[li][a:b]
        multi = len(fragments) > 1
        km = _KEYVAL_RE.match(text)
        if km:
            arg = Argument(km.group(1))
            vtext = km.group(2)
            if vtext.strip() or multi:
                va = a + text.index("=", len(km.group(1))) + 1
                va += len(self.lines[li][va:b]) - len(self.lines[li][va:b].lstrip())
                if multi:
                    arg.expression = True
                    arg.values.append(Token(li, va, fragments[-1][2],
                                            " ".join([self.lines[li][va:b]] + [self.lines[x][p:q] for x, p, q in fragments[1:]])))
                else:
                    arg.values.append(Token(li, va, b, self.lines[li][va:b]))
                    if "(" in vtext:
                        arg.expression = True
            st.arguments.append(arg)
            return
        value = NUMBER_RE.match(text) or _DEG_NUMBER_RE.match(text) or text[:1] in "'\""
        if value and st.arguments and not st.arguments[-1].flag and not multi:
            st.arguments[-1].values.append(Token(li, a, b, text))
            return
        if _IDENT_RE.match(text) and not multi:
            st.arguments.append(Argument(text, flag=True))
            return
        # anything else (an expression continuing a FUNCTION, a bare value with no keyword)
        if st.arguments and not st.arguments[-1].flag:
            st.arguments[-1].expression = True
            st.arguments[-1].values.append(Token(li, a, fragments[-1][2], text))
        else:
            st.arguments.append(Argument(text, flag=True))

    # -- lookup -------------------------------------------------------------------------------
    def find(self, element: str, key: str = "") -> Statement:
        """Statement by ``TYPE/ID``, by ``TYPE`` for statements without an id (``UNITS``), or by
        ADAMS/View name (exact, or a unique dotted suffix)."""
        el = element.strip()
        m = _ELEMENT_ID_RE.match(el)
        if m:
            st = self._by_label.get((m.group(1).upper(), int(m.group(2))))
            if st is None:
                known = sorted({s.label for s in self.statements if s.kind.upper() == m.group(1).upper()})
                hint = f" ({len(known)} {m.group(1).upper()} statements: {', '.join(known[:6])}{'...' if len(known) > 6 else ''})" if known else ""
                raise SpecError(self.file, key or element, f"a statement present in the dataset{hint}", el)
            return st
        bare = el.rstrip("/").strip()
        if _IDENT_RE.match(bare) and bare not in self._by_view:
            # a statement without an id (UNITS/, ACCGRAV/, OUTPUT/): by its type, when unique
            same = [s for s in self.statements if s.kind.upper() == bare.upper() and s.id is None]
            if len(same) == 1:
                return same[0]
        name = el.lstrip(".")
        if name in self._by_view:
            found = self._by_view[name]
        else:
            found = [s for v, ss in self._by_view.items() if v.endswith("." + name) for s in ss]
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            raise SpecError(self.file, key or element, "a unique ADAMS/View name (several elements match; give more of the name or TYPE/ID)", el)
        near = difflib.get_close_matches(name, list(self._by_view), n=3, cutoff=0.6)
        hint = f" (did you mean {', '.join(near)}?)" if near else ""
        raise SpecError(self.file, key or element, f"an adams_view_name or TYPE/ID present in the dataset{hint}", el)

    def _resolve(self, address: str) -> tuple[Statement, Argument, int | None]:
        m = _ADDR_RE.match(address.strip())
        if not m:
            raise SpecError(self.file, address, "an address ELEMENT:KEYWORD (e.g. 'SPLINE/272:Y' or 'model.part.spline:Y')", address)
        st = self.find(m.group("element"), address)
        arg = st.argument(m.group("key"))
        if arg is None:
            have = ", ".join(a.keyword for a in st.arguments) or "none"
            raise SpecError(self.file, address, f"an argument of {st.label} (it has {have})", m.group("key"))
        idx = int(m.group("index")) if m.group("index") is not None else None
        if idx is not None and not (-len(arg.values) <= idx < len(arg.values)):
            raise SpecError(self.file, address, f"an index within 0..{len(arg.values) - 1}", idx)
        return st, arg, idx

    def get(self, address: str):
        """Value(s) at ``address``: a float, a list of floats, a string (or list of strings)."""
        st, arg, idx = self._resolve(address)
        if arg.flag:
            return True
        if idx is not None:
            return self._value(arg.values[idx])
        vals = [self._value(t) for t in arg.values]
        if len(vals) == 1 and not self._is_list_argument(arg):
            return vals[0]
        return vals

    @staticmethod
    def _is_list_argument(arg: Argument) -> bool:
        return len(arg.values) != 1

    @staticmethod
    def _value(tok: Token):
        n = tok.number
        if n is not None:
            return n
        t = tok.text
        if len(t) >= 2 and t[0] == t[-1] and t[0] in "'\"":
            return t[1:-1]
        return t

    # -- editing ------------------------------------------------------------------------------
    def set(self, address: str, value) -> None:
        self.apply({address: value})

    def scale(self, address: str, factor: float) -> None:
        """Multiply the numeric value(s) at ``address`` by ``factor`` (thesis Fig. 4.4)."""
        cur = self.get(address)
        if isinstance(cur, list):
            if not all(isinstance(v, float) for v in cur):
                raise SpecError(self.file, address, "numeric values to scale", cur)
            self.set(address, [v * factor for v in cur])
        elif isinstance(cur, float):
            self.set(address, cur * factor)
        else:
            raise SpecError(self.file, address, "a numeric value to scale", cur)

    def apply(self, edits: dict[str, object] | Iterable[tuple[str, object]]) -> list[str]:
        """Apply several edits at once; returns the addresses whose text changed.

        Values: a number, a string, or a sequence (one item per value of the argument; a
        different length rewrites the whole value list).
        """
        items = list(edits.items()) if isinstance(edits, dict) else list(edits)
        replacements: dict[int, list[tuple[int, int, str]]] = {}
        resized: list[tuple[str, Statement, Argument, list]] = []
        targets_seen: set[tuple[int, int]] = set()
        changed: list[str] = []
        for address, value in items:
            st, arg, idx = self._resolve(address)
            if arg.flag:
                raise SpecError(self.file, address, "an argument with values (this is a conditional keyword)", arg.keyword)
            if arg.expression and not isinstance(value, str):
                raise SpecError(self.file, address, "a string (this argument is an expression)", value)
            toks = [arg.values[idx]] if idx is not None else list(arg.values)
            if isinstance(value, (list, tuple)):
                new = list(value)
                if idx is not None:
                    raise SpecError(self.file, address, "a single value for an indexed address", value)
            else:
                new = [value]
            ident = (id(st), id(arg)) if idx is None else (id(st), id(arg) * 1000 + idx)
            if ident in targets_seen:
                raise SpecError(self.file, address, "one edit per value (this one is addressed twice)")
            targets_seen.add(ident)
            if len(new) != len(toks):
                resized.append((address, st, arg, new))
                changed.append(address)
                continue
            did = False
            for tok, v in zip(toks, new):
                text = self._value_text(tok, v, address)
                if text != tok.text:
                    replacements.setdefault(tok.line, []).append((tok.start, tok.end, text))
                    did = True
            if did:
                changed.append(address)
        # same-length edits: per line, right to left, so earlier columns stay valid
        for li, reps in replacements.items():
            line = self.lines[li]
            for a, b, text in sorted(reps, reverse=True):
                line = line[:a] + text + line[b:]
            self.lines[li] = line
        # lines now too long: join each run of edited continuation lines and re-break it at
        # argument commas (bottom-up, so the indices of the runs above stay valid)
        for run in reversed(self._runs(sorted(replacements))):
            if any(len(self.lines[k]) > self.max_line for k in run):
                joined = self.lines[run[0]] + "".join(self.lines[k].lstrip() for k in run[1:])
                self._replace_lines(run[0], run[-1], [joined], where=f"line {run[0] + 1}")
        if replacements:
            self._parse()
        for address, _st, _arg, new in resized:
            st, arg, _ = self._resolve(address)  # positions after the edits above
            self._rewrite_values(address, st, arg, new)
            self._parse()
        return changed

    def _runs(self, lines: list[int]) -> list[list[int]]:
        """Group edited line indices into runs of consecutive lines that continue one another
        and carry no comment except on the last line."""
        runs: list[list[int]] = []
        for li in lines:
            if runs and li == runs[-1][-1] + 1 and self.lines[li].lstrip().startswith(",") \
                    and _code_end(self.lines[runs[-1][-1]]) == len(self.lines[runs[-1][-1]]):
                runs[-1].append(li)
            else:
                runs.append([li])
        return runs

    def _value_text(self, tok: Token, v, address: str) -> str:
        old = tok.number
        if isinstance(v, bool):
            raise SpecError(self.file, address, "a number or a string", v)
        if isinstance(v, (int, float)):
            if old is not None and float(v) == old:
                return tok.text  # unchanged values keep their text, byte for byte
            try:
                text = format_number(float(v), self.digits)
            except ValueError:
                raise SpecError(self.file, address, "a finite number", v) from None
            return text + ("D" if tok.degrees else "")
        if isinstance(v, str):
            if old is not None:
                if parse_number(v) is None:
                    raise SpecError(self.file, address, "a number (the dataset holds a number here)", v)
                return v.strip()
            quoted = len(tok.text) >= 2 and tok.text[0] == tok.text[-1] and tok.text[0] in "'\""
            bad = _FORBIDDEN_IN_STRING & set(v)
            if bad and not quoted and not (tok.text and "(" in tok.text):
                raise SpecError(self.file, address, f"a string without {' '.join(sorted(bad))} (ADAMS treats them as delimiters)", v)
            return f"{tok.text[0]}{v}{tok.text[0]}" if quoted else v
        raise SpecError(self.file, address, "a number, a string or a list of them", v)

    def _rewrite_values(self, address: str, st: Statement, arg: Argument, new: list) -> None:
        """Replace the whole value list of ``arg`` (a different number of values)."""
        if not new:
            raise SpecError(self.file, address, "at least one value", new)
        if not arg.values:
            raise SpecError(self.file, address, "an argument that has values to replace")
        first, last = arg.values[0], arg.values[-1]
        texts = []
        for v in new:
            if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                raise SpecError(self.file, address, "numbers or strings", v)
            if isinstance(v, str):
                bad = set("!;") if arg.expression else _FORBIDDEN_IN_STRING
                if bad & set(v) or "\n" in v:
                    raise SpecError(self.file, address, f"a single-line string without {' '.join(sorted(bad))} (ADAMS delimiters)", v)
                texts.append(v)
            else:
                try:
                    texts.append(format_number(float(v), self.digits) + ("D" if first.degrees else ""))
                except ValueError:
                    raise SpecError(self.file, address, "finite numbers", v) from None
        prefix = self.lines[first.line][:first.start]
        tail_line = self.lines[last.line]
        ce = _code_end(tail_line)
        suffix_code = tail_line[last.end:ce]
        comment = tail_line[ce:]
        kept_comments = [self.lines[j] for j in range(first.line + 1, last.line)
                         if not self.lines[j][:_code_end(self.lines[j])].strip() and self.lines[j].strip()]
        new_line = prefix + ", ".join(texts) + suffix_code + comment
        self._replace_lines(first.line, last.line, [new_line] + kept_comments, where=address)

    def _replace_lines(self, a: int, b: int, new_lines: Sequence[str], where: str) -> None:
        eol = self.eols[b] or self.eols[a] or "\n"
        out: list[str] = []
        for ln in new_lines:
            out.extend(self._wrap(ln, where))
        eols = [eol] * len(out)
        if not self.eols[b]:
            eols[-1] = ""  # the file's last line had no line end: keep it so
        self.lines[a:b + 1] = out
        self.eols[a:b + 1] = eols

    def _wrap(self, line: str, where: str) -> list[str]:
        """Break ``line`` at top-level commas into lines of at most ``max_line`` columns."""
        if len(line) <= self.max_line:
            return [line]
        ce = _code_end(line)
        code, comment = line[:ce].rstrip(), line[ce:]
        pieces: list[str] = []
        start = 0
        for i in _top_level_commas(code, 0, len(code), 0, clamp=False)[0]:
            if i > start:
                pieces.append(code[start:i])
                start = i
        pieces.append(code[start:])
        out: list[str] = []
        cur = pieces[0]
        for p in pieces[1:]:
            if len(cur) + len(p) <= self.max_line:
                cur += p
            else:
                out.append(cur.rstrip())
                cur = ", " + p[1:].lstrip() if p.startswith(",") else p
        out.append(cur)
        for ln in out:
            if len(ln) > self.max_line:
                raise SpecError(self.file, where, f"values that fit in {self.max_line} columns per line", ln.strip())
        if comment:
            if len(out[-1]) + 1 + len(comment) <= self.max_line:
                out[-1] = out[-1] + " " + comment if not out[-1].endswith(" ") else out[-1] + comment
            else:
                out.append(comment)
        return out

    # -- references to other files ----------------------------------------------------------------
    def string_values(self) -> list[tuple[Statement, Argument, Token]]:
        """Every ``STRING/id, STRING = ...`` value (ADAMS stores file references there)."""
        out = []
        for st in self.statements:
            if st.kind.upper() == "STRING":
                arg = st.argument("STRING")
                if arg and arg.values:
                    out.append((st, arg, arg.values[0]))
        return out

    def relink(self, names: dict[str, str]) -> list[str]:
        """Point STRING statements that reference one of ``names`` (original basename -> new
        name) at the new name; returns the addresses changed.

        A reference matches when its last path component (after ``/``, ``\\`` or ``://``)
        equals a key, case-insensitively; ADAMS/Car database prefixes (``mdids://...``) are dropped.
        """
        lower = {k.lower(): v for k, v in names.items()}
        edits = {}
        for st, _arg, tok in self.string_values():
            val = self._value(tok)
            if not isinstance(val, str):
                continue
            base = re.split(r"[\\/]", val)[-1]
            if base.lower() in lower and val != lower[base.lower()]:
                edits[f"{st.label}:STRING"] = lower[base.lower()]
        if edits:
            self.apply(edits)
        return sorted(edits)
