"""BIIMAPS plans as XML (thesis 5.3.8): load, dump and the shared reader behind ``delphis validate``.

The dialect is the one of thesis Figure 5.4 (``<goal>``, ``<dependency>``,
``<condition>``, ``<operation><waypoint>`` with its ``<request>`` and its
``<tolerence>`` -- the thesis's spelling, kept so the excerpt loads as written),
wrapped in a ``<plan>`` that adds constants, templates for discovered targets and
an optional geodetic origin. ``docs/plan-format.md`` describes every element.

Plans arrive from operators and planners, so the input is treated as hostile:
DOCTYPE and ENTITY declarations are refused before parsing (a billion-laughs or
external-entity file costs nothing), the file size and nesting depth are
bounded, and lxml runs without entity resolution, network or DTD loading.

One reader serves both :func:`load_plan`, which stops at the first problem and
raises :class:`PlanError`, and :func:`delphis.plan.lint.validate_file`, which
collects every problem; both therefore agree on what a plan means and where
(file, line, column, goal) each problem lies.
"""

from __future__ import annotations

import bisect
import contextlib
import difflib
import gc
import math
import os
import re
from dataclasses import dataclass, fields
from typing import Iterable

from lxml import etree

from delphis.plan.model import (
    THESIS_CONSTANTS, THIS, AllOf, AnyOf, AtLeast, BatteryAbove, Completed, Goal, Hold,
    Investigate, Message, Not, PayloadHealthy, PayloadSwitch, Plan, PlanError, TimeWindow,
    Waypoint, expr_refs,
)

MAX_BYTES = 16 * 1024 * 1024
MAX_DEPTH = 64
FORMAT_VERSION = "1"

_CONSTANT_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")
_DTD_MARK = re.compile(r"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)
_DTD_MARK_BYTES = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)
_START_TAG = re.compile(r"<!--.*?-->|<!\[CDATA\[.*?\]\]>|<\?.*?\?>|<([A-Za-z_][^\s/>]*)", re.DOTALL)


class _Names(frozenset):
    """Allowed names: a set for fast checks that remembers the documented order for messages."""

    def __new__(cls, *names: str):
        self = super().__new__(cls, names)
        self.order = names
        return self

    def __iter__(self):
        return iter(self.order)


GOAL_ATTRS = _Names("name", "priority", "payloads", "executionLock", "completionLock", "invalidated",
                    "targetTemplate", "description")
GOAL_CHILDREN = ("dependency", "condition", "constraint", "operation", "goal")
EXPRESSIONS = ("completed", "message", "and", "or", "not", "atLeast")
OPERATIONS = ("waypoint", "hold", "investigate", "payload")
CONSTRAINTS = ("battery", "payload", "time")
KNOWN_ELEMENTS = frozenset(("plan", "origin", "constants", "constant", "templates", "template",
                            "request", "tolerence", "coordinate", "speed", "heading", "altitude")
                           + GOAL_CHILDREN + EXPRESSIONS + OPERATIONS + CONSTRAINTS)


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a plan, located in its source and naming the goal concerned."""

    file: str
    line: int
    col: int
    message: str
    goal: str | None = None
    severity: str = "error"  # error | warning

    def __str__(self) -> str:
        what = f"goal '{self.goal}': " if self.goal else ""
        return f"{self.file}:{self.line}:{self.col}: {self.severity}: {what}{self.message}"

    def to_error(self) -> PlanError:
        return PlanError(self.message, goal=self.goal, file=self.file, line=self.line, col=self.col)


_VALUE_ATTRS = _Names("value", "ref")
_XYZ = _Names("x", "y", "z")
_WAYPOINT_ATTRS = _Names("enable", "absolute", "local", "mode")
_REF = _Names("ref")
_NO_NAMES = _Names()
_A_AFTER_BEFORE = _Names("after", "before")
_A_DURATION = _Names("duration")
_A_K = _Names("k")
_A_LAT_LON_ALT = _Names("lat", "lon", "alt")
_A_MIN = _Names("min")
_A_NAME = _Names("name")
_A_NAME_HEALTHY = _Names("name", "healthy")
_A_NAME_STATE = _Names("name", "state")
_A_NAME_VALUE = _Names("name", "value")
_A_NAME_VERSION = _Names("name", "version")
_BOOLEANS = {"true": True, "false": False, "1": True, "0": False}


def suggest(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices``, or nothing when none is close."""
    close = difflib.get_close_matches(word, sorted(set(choices)), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def format_number(value: float) -> str:
    """Shortest text that reads back as exactly ``value`` (integers without a trailing .0)."""
    if float(value).is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(float(value))


# ---------------------------------------------------------------------------
# Source text: size, DOCTYPE refusal, parsing, positions.


class Source:
    """The text of one plan and where each of its elements and attributes starts.

    lxml reports only the line on which a start tag *ends*, and no column, so
    start tags are located by scanning the text once; elements and start tags
    appear in the same order, comments and CDATA being skipped by both.
    """

    def __init__(self, data: bytes, file: str):
        self.file = file
        self.data = data
        self._text: str | None = None
        self._line_starts: list[int] | None = None
        self._offsets: dict | None = None
        self._elements: list = []
        self.root = None

    @property
    def text(self) -> str:
        if self._text is None:
            self._text = _decode(self.data)
        return self._text

    def pos_of_offset(self, offset: int) -> tuple[int, int]:
        if self._line_starts is None:
            self._line_starts = [0] + [m.end() for m in re.finditer("\n", self.text)]
        i = bisect.bisect_right(self._line_starts, offset) - 1
        return i + 1, offset - self._line_starts[i] + 1

    def _index(self) -> dict:
        """Start offset of every element; built on first use, since only problems need columns."""
        if self._offsets is None:
            self._offsets = {}
            if self.root is not None:
                starts = [m.start() for m in _START_TAG.finditer(self.text) if m.group(1)]
                self._elements = list(self.root.iter(etree.Element))
                if len(starts) == len(self._elements):
                    self._offsets = dict(zip(self._elements, starts))
        return self._offsets

    def pos(self, el, attr: str | None = None) -> tuple[int, int]:
        if el is None:
            return 0, 0
        offset = self._index().get(el)
        if offset is None:
            return (el.sourceline or 0), 1
        if attr is not None:
            m = re.compile(r"\s" + re.escape(attr) + r"\s*=").search(self.text, offset, offset + 4000)
            if m:
                offset = m.start() + 1
        return self.pos_of_offset(offset)


def _decode(data: bytes) -> str:
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        return data.decode("utf-16", errors="replace")
    return data.decode("utf-8-sig", errors="replace")


def read_source(path: str | os.PathLike) -> Source:
    """Read a plan file, refusing one too large to be a plan before reading it."""
    file = os.fspath(path)
    try:
        size = os.path.getsize(file)
        if size > MAX_BYTES:
            raise PlanError(f"file is {size} bytes; plans are limited to {MAX_BYTES} bytes", file=file,
                            line=0, col=0)
        with open(file, "rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise PlanError(f"cannot read plan: {exc.strerror or exc}", file=file, line=0, col=0) from None
    return Source(data, file)


def _parser() -> etree.XMLParser:
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False,
                           dtd_validation=False, remove_blank_text=False, collect_ids=False)


def parse_source(src: Source) -> tuple[object | None, list[Problem]]:
    """Parse ``src`` safely; return (root element or None, problems that stop the reading)."""
    if len(src.data) > MAX_BYTES:
        return None, [Problem(src.file, 0, 0, f"plan is {len(src.data)} bytes; plans are limited to "
                                                f"{MAX_BYTES} bytes")]
    m = _DTD_MARK_BYTES.search(src.data)
    if m:
        m = _DTD_MARK.search(src.text)
    elif src.data.startswith((b"\xff\xfe", b"\xfe\xff")):
        m = _DTD_MARK.search(src.text)
    if m:
        line, col = src.pos_of_offset(m.start())
        return None, [Problem(src.file, line, col,
                              f"<!{m.group(1).upper()}> declarations are not allowed in plans (entities "
                              "can expand to gigabytes or read local files); remove the DOCTYPE block")]
    try:
        root = etree.fromstring(src.data, _parser())
    except etree.XMLSyntaxError as exc:
        # The parser stops at the first fatal error, so there is exactly one to report.
        line, col = exc.position if exc.position else (exc.lineno or 0, 0)
        message = re.sub(r", line \d+, column \d+$", "", exc.msg or "syntax error")
        return None, [Problem(src.file, line or 0, col or 0, f"malformed XML: {message}")]
    if root.getroottree().docinfo.internalDTD is not None or root.getroottree().docinfo.doctype:
        return None, [Problem(src.file, 1, 1, "DOCTYPE declarations are not allowed in plans")]
    src.root = root
    too_deep = root.xpath("/" + "/".join(["*"] * (MAX_DEPTH + 1)))
    if too_deep:
        line, col = src.pos(too_deep[0])
        return None, [Problem(src.file, line, col,
                              f"elements are nested more than {MAX_DEPTH} deep; plans are limited to "
                              f"{MAX_DEPTH} levels")]
    return root, []


# ---------------------------------------------------------------------------
# The reader: XML elements to model objects, reporting every problem it meets.


class _Skip(Exception):
    """Raised inside the reader to abandon the element being read (the problem is already reported)."""


@dataclass
class RefSite:
    """Where a goal refers to another goal, so problems about the reference point at it."""

    goal: str
    ref: str
    kind: str  # dependency | condition
    el: object
    src: "Source"

    @property
    def pos(self) -> tuple[int, int]:
        return self.src.pos(self.el, "ref")


class Reader:
    """Turns a parsed plan into model objects, calling ``report`` for each problem.

    With ``strict`` the first problem is raised as :class:`PlanError`;
    otherwise reading carries on past it (dropping the broken part) so that
    the lint can report everything wrong with a file in one pass.
    """

    def __init__(self, src: Source, *, strict: bool):
        self.src = src
        self.strict = strict
        self.problems: list[Problem] = []
        self.constants: dict[str, float] = {}
        self.templates: dict[str, Goal] = {}
        self.goal_elements: dict[str, object] = {}
        self.template_elements: dict[str, object] = {}
        self.target_template_elements: dict[str, object] = {}
        self.ref_sites: list[RefSite] = []
        self.broken_operations: set[str] = set()
        self._goal: str | None = None
        self._in_template = False
        self._sites: list[RefSite] | None = None

    # -- reporting -----------------------------------------------------------

    def problem(self, el, message: str, *, attr: str | None = None, goal: str | None = None,
                severity: str = "error") -> None:
        line, col = self.src.pos(el, attr)
        p = Problem(self.src.file, line, col, message, goal if goal is not None else self._goal, severity)
        if self.strict and severity == "error":
            raise p.to_error()
        self.problems.append(p)

    def fail(self, el, message: str, *, attr: str | None = None) -> None:
        self.problem(el, message, attr=attr)
        raise _Skip

    def goal_pos(self, name: str) -> tuple[int, int] | None:
        el = self.goal_elements.get(name)
        return None if el is None else self.src.pos(el)

    def template_pos(self, name: str) -> tuple[int, int]:
        return self.src.pos(self.template_elements.get(name))

    def target_template_pos(self, name: str) -> tuple[int, int] | None:
        el = self.target_template_elements.get(name)
        return None if el is None else self.src.pos(el, "targetTemplate")

    # -- small helpers ---------------------------------------------------------

    def children(self, el, allowed) -> list:
        """Element children of ``el``, reporting (and dropping) unknown ones."""
        out = [child for child in el if child.tag in allowed]
        if len(out) != len(el):
            for child in el:
                if child.tag not in allowed:
                    self.unknown(child, el, allowed)
        return out

    def unknown(self, child, parent, allowed) -> None:
        """Report ``child`` as not allowed in ``parent`` (comments and processing instructions are fine)."""
        tag = child.tag
        if not isinstance(tag, str):
            return
        hint = suggest(tag, allowed)
        if not hint and tag not in KNOWN_ELEMENTS:
            hint = suggest(tag, KNOWN_ELEMENTS)
        where = "; allowed here: " + ", ".join(f"<{a}>" for a in allowed) if allowed else ""
        kind = "element" if tag in KNOWN_ELEMENTS else "unknown element"
        self.problem(child, f"{kind} <{tag}> is not allowed inside <{parent.tag}>{hint}{where}")

    def attrs(self, el, allowed) -> None:
        keys = el.keys()
        if not keys or (isinstance(allowed, _Names) and allowed.issuperset(keys)):
            return
        for name in keys:
            if name not in allowed:
                listing = ", ".join(allowed) if allowed else "none"
                self.problem(el, f"unknown attribute '{name}' on <{el.tag}>{suggest(name, allowed)}; "
                                 f"allowed: {listing}", attr=name)

    def required(self, el, attr: str) -> str:
        value = el.get(attr)
        if value is None or not value.strip():
            self.fail(el, f"<{el.tag}> needs a '{attr}' attribute")
        return value.strip()

    def boolean(self, el, attr: str, default: bool | None = False) -> bool | None:
        value = el.get(attr)
        if value is None:
            return default
        if value in _BOOLEANS:
            return _BOOLEANS[value]
        v = value.strip().lower()
        if v in ("true", "1"):
            return True
        if v in ("false", "0"):
            return False
        self.problem(el, f"'{attr}' must be true or false, not {value!r}", attr=attr)
        return default

    def integer(self, el, attr: str) -> int | None:
        value = el.get(attr)
        if value is None:
            return None
        try:
            return int(value.strip())
        except ValueError:
            self.problem(el, f"'{attr}' must be a whole number, not {value!r}", attr=attr)
            return None

    def constant(self, name: str, el, attr: str) -> float | None:
        if name in self.constants:
            return self.constants[name]
        if name in THESIS_CONSTANTS:
            return THESIS_CONSTANTS[name]
        known = set(self.constants) | set(THESIS_CONSTANTS)
        self.problem(el, f"'{attr}' refers to unknown constant '{name}'{suggest(name, known)}", attr=attr)
        return None

    def number(self, el, attr: str, field: str | None, refs: list | None, *,
               required: bool = False, default: float | None = None) -> float | None:
        """A numeric attribute: a literal, or the name of a constant (recorded in ``refs``)."""
        value = el.get(attr)
        if value is not None:
            try:
                number = float(value)
            except ValueError:
                pass
            else:
                if number - number == 0.0:  # finite
                    return number
        if value is None:
            if required:
                self.fail(el, f"<{el.tag}> needs a '{attr}' attribute")
            return default
        text = value.strip()
        try:
            number = float(text)
        except ValueError:
            if not _CONSTANT_NAME.match(text):
                self.problem(el, f"'{attr}' must be a number or a constant name, not {value!r}", attr=attr)
                if required:
                    raise _Skip from None
                return default
            number = self.constant(text, el, attr)
            if number is None:
                if required:
                    raise _Skip from None
                return default
            if refs is not None and field is not None:
                refs.append((field, text))
            return number
        if not math.isfinite(number):
            self.problem(el, f"'{attr}' must be a finite number, not {value!r}", attr=attr)
            return default
        return number

    def value_element(self, el, field: str, refs: list) -> float | None:
        """``<speed value="1.5"/>`` or ``<speed ref="stdSpeed"/>``: a single number, maybe named."""
        ref = el.get("ref")
        if ref is not None and len(el.attrib) == 1 and not len(el):
            number = self.constants.get(ref)
            if number is None:
                number = THESIS_CONSTANTS.get(ref)
            if number is not None:
                refs.append((field, ref))
                return number
        if not _VALUE_ATTRS.issuperset(el.keys()):
            self.attrs(el, _VALUE_ATTRS)
        if len(el):
            self.children(el, ())
        ref = el.get("ref")
        if ref is not None and el.get("value") is not None:
            self.problem(el, f"<{el.tag}> has both 'value' and 'ref'; give one")
        if ref is not None:
            ref = ref.strip()
            number = self.constant(ref, el, "ref")
            if number is not None:
                refs.append((field, ref))
            return number
        if el.get("value") is None:
            self.problem(el, f"<{el.tag}> needs a 'value' or a 'ref' attribute")
            return None
        return self.number(el, "value", field, refs)

    # -- document ----------------------------------------------------------------

    def read(self, root) -> Plan | None:
        """Read the whole document; None when nothing usable remains."""
        name = None
        origin = None
        for text in ([] if self.strict else root.xpath("//text()[normalize-space()]")):
            parent = text.getparent()
            where = f"after <{parent.tag}>" if text.is_tail else f"inside <{parent.tag}>"
            owner = parent.getparent() if text.is_tail else parent
            while owner is not None and owner.tag != "goal":
                owner = owner.getparent()
            self.problem(parent, f"unexpected text {text.strip()[:30]!r} {where}",
                         goal=owner.get("name") if owner is not None else None)
        if root.tag == "goal":
            goal = self.goal_or_none(root)
            return None if goal is None else self.make_plan(goal, None, None)
        if root.tag != "plan":
            self.problem(root, f"the document element must be <plan>, not <{root.tag}>"
                               f"{suggest(root.tag, ('plan', 'goal'))}")
            return None
        if not _A_NAME_VERSION.issuperset(root.keys()):
            self.attrs(root, _A_NAME_VERSION)
        name = root.get("name")
        version = root.get("version")
        if version is not None and version.strip() != FORMAT_VERSION:
            self.problem(root, f"plan format version {version!r} is not supported (this is version "
                               f"{FORMAT_VERSION})", attr="version")
        kids = self.children(root, ("origin", "constants", "templates", "goal"))
        for el in kids:
            if el.tag == "constants":
                self.read_constants(el)
        for el in kids:
            if el.tag == "origin":
                if origin is not None:
                    self.problem(el, "more than one <origin>")
                origin = self.read_origin(el)
        for el in kids:
            if el.tag == "templates":
                self.read_templates(el)
        goals = [el for el in kids if el.tag == "goal"]
        if not goals:
            self.problem(root, "the plan has no root <goal>")
            return None
        for extra in goals[1:]:
            self.problem(extra, "a plan has exactly one root <goal>; put these goals inside it")
        root_goal = self.goal_or_none(goals[0])
        if root_goal is None:
            return None
        return self.make_plan(root_goal, name, origin)

    def make_plan(self, root_goal: Goal, name: str | None, origin) -> Plan | None:
        try:
            return Plan(root_goal, name=name, constants=self.constants, templates=self.templates,
                        origin=origin, source=self.src.file)
        except PlanError as exc:  # duplicates are reported (and dropped) before this in lint mode
            if self.strict:
                raise
            self.problems.append(Problem(self.src.file, exc.line or 0, 0, exc.message, exc.goal))
            return None

    def read_constants(self, el) -> None:
        if not _NO_NAMES.issuperset(el.keys()):
            self.attrs(el, _NO_NAMES)
        for c in self.children(el, ("constant",)):
            try:
                if not _A_NAME_VALUE.issuperset(c.keys()):
                    self.attrs(c, _A_NAME_VALUE)
                if len(c):
                    self.children(c, ())
                name = self.required(c, "name")
                if not _CONSTANT_NAME.match(name):
                    self.fail(c, f"constant name {name!r} must start with a letter and use only letters, "
                                 "digits, '_', '.' and '-'", attr="name")
                try:
                    float(name)
                    self.fail(c, f"constant name {name!r} reads as a number", attr="name")
                except ValueError:
                    pass
                if name in self.constants:
                    self.fail(c, f"constant '{name}' is defined twice", attr="name")
                text = self.required(c, "value")
                try:
                    value = float(text)
                except ValueError:
                    self.fail(c, f"constant '{name}' must have a numeric value, not {text!r}", attr="value")
                if not math.isfinite(value):
                    self.fail(c, f"constant '{name}' must be finite, not {text!r}", attr="value")
                self.constants[name] = value
            except _Skip:
                pass

    def read_origin(self, el):
        if not _A_LAT_LON_ALT.issuperset(el.keys()):
            self.attrs(el, _A_LAT_LON_ALT)
        if len(el):
            self.children(el, ())
        try:
            lat = self.number(el, "lat", None, None, required=True)
            lon = self.number(el, "lon", None, None, required=True)
        except _Skip:
            return None
        alt = self.number(el, "alt", None, None, default=0.0)
        if lat is not None and not -90 <= lat <= 90:
            self.problem(el, f"latitude {lat} is outside -90..90", attr="lat")
        if lon is not None and not -180 <= lon <= 180:
            self.problem(el, f"longitude {lon} is outside -180..180", attr="lon")
        if lat is None or lon is None:
            return None
        return (lat, lon, alt if alt is not None else 0.0)

    def read_templates(self, el) -> None:
        if not _NO_NAMES.issuperset(el.keys()):
            self.attrs(el, _NO_NAMES)
        for t in self.children(el, ("template",)):
            try:
                if not _A_NAME.issuperset(t.keys()):
                    self.attrs(t, _A_NAME)
                name = self.required(t, "name")
                goals = [g for g in self.children(t, ("goal",))]
                if len(goals) != 1:
                    self.fail(t, f"template '{name}' must contain exactly one <goal>, not {len(goals)}")
                if name in self.templates:
                    self.fail(t, f"template '{name}' is defined twice", attr="name")
                self._in_template = True
                try:
                    goal = self.goal_or_none(goals[0])
                finally:
                    self._in_template = False
                if goal is None:
                    continue
                if goal.children:
                    self.problem(goals[0], f"template '{name}' has sub-goals; a target goal is created "
                                           "from the template's own goal only, so they would be dropped",
                                 goal=goal.name)
                self.templates[name] = goal
                self.template_elements[name] = t
            except _Skip:
                pass

    # -- goals -------------------------------------------------------------------

    def goal_or_none(self, el) -> Goal | None:
        try:
            return self.goal(el)
        except _Skip:
            return None

    def goal(self, el) -> Goal:
        outer_goal, outer_sites = self._goal, self._sites
        a = dict(el.items())
        name = a.get("name")
        if name is None or not name.strip():
            self._goal = outer_goal
            self.fail(el, "<goal> needs a 'name' attribute" +
                      (f" (inside goal '{outer_goal}')" if outer_goal else ""))
        name = name.strip()
        if name == THIS:
            self.fail(el, f"'{THIS}' is reserved (it means the goal itself in expressions); "
                          "choose another goal name", attr="name")
        self._goal = name
        self._sites = []
        try:
            if not GOAL_ATTRS.issuperset(a):
                self.attrs(el, GOAL_ATTRS)
            return self._goal_body(el, name, a)
        finally:
            if self._sites and not self._in_template:
                self.ref_sites.extend(self._sites)
            self._goal, self._sites = outer_goal, outer_sites

    def _goal_body(self, el, name: str, a: dict) -> Goal:
        duplicate_of = None
        if not self._in_template:
            if name in self.goal_elements:
                duplicate_of = self.goal_pos(name)
            else:
                self.goal_elements[name] = el
        payloads = a.get("payloads")
        payloads = frozenset(payloads.split()) if payloads else frozenset()
        target_template = a.get("targetTemplate")
        if target_template is not None:
            target_template = target_template.strip() or None
            if target_template is not None and not self._in_template:
                self.target_template_elements[name] = el
        goal = _construct(
            Goal,
            name=name,
            children=[],
            operation=None,
            condition=None,
            dependency=None,
            constraints=(),
            priority=None if a.get("priority") is None else self.integer(el, "priority"),
            payloads=payloads,
            execution_lock=False if "executionLock" not in a else bool(self.boolean(el, "executionLock")),
            completion_lock=False if "completionLock" not in a else bool(self.boolean(el, "completionLock")),
            invalidated=False if "invalidated" not in a else bool(self.boolean(el, "invalidated")),
            target_template=target_template,
            description=a.get("description"),
            line=el.sourceline,
        )
        dependencies, conditions, constraints = [], [], []
        operation_seen = False
        for child in el:
            tag = child.tag
            try:
                if tag == "goal":
                    goal.children.append(self.goal(child))
                elif tag == "operation":
                    if operation_seen:
                        self.fail(child, "more than one <operation>; a goal has one (put further "
                                         "operations on sub-goals)")
                    operation_seen = True
                    goal.operation = self.operation(child)
                elif tag == "dependency":
                    dependencies.append(self.dependency(child))
                elif tag == "condition":
                    if not _NO_NAMES.issuperset(child.keys()):
                        self.attrs(child, _NO_NAMES)
                    conditions.extend(self.expr_list(child, "condition"))
                elif tag == "constraint":
                    constraints.extend(self.constraints(child))
                else:
                    self.unknown(child, el, GOAL_CHILDREN)
            except _Skip:
                if tag == "operation":
                    self.broken_operations.add(name)
        if dependencies:
            goal.dependency = _conjunction(dependencies)
        if conditions:
            goal.condition = _conjunction(conditions)
        if constraints:
            goal.constraints = tuple(constraints)
        if duplicate_of is not None:
            self.fail(el, f"duplicate goal name '{name}' (first defined at line {duplicate_of[0]}); "
                          "goal names must be unique because vehicles refer to goals by name", attr="name")
        return goal

    # -- expressions -------------------------------------------------------------

    def dependency(self, el):
        if not _REF.issuperset(el.keys()):
            self.attrs(el, _REF)
        ref = el.get("ref")
        kids = self.children(el, EXPRESSIONS)
        if ref is not None:
            if kids:
                self.fail(el, "<dependency> has both a 'ref' and a nested expression; give one")
            ref = ref.strip()
            self._site(el, ref, "dependency")
            return Completed(ref)
        if not kids:
            self.fail(el, "<dependency> is empty; give ref=\"GOAL\" or an expression such as <completed>")
        return _conjunction([self.expr(k, "dependency") for k in kids])

    def expr_list(self, el, kind: str) -> list:
        kids = self.children(el, EXPRESSIONS)
        if not kids:
            self.fail(el, f"<{el.tag}> is empty; give an expression such as <completed ref=\"this\"/>")
        out = []
        for k in kids:
            try:
                out.append(self.expr(k, kind))
            except _Skip:
                pass
        if not out:
            raise _Skip
        return out

    def expr(self, el, kind: str):
        tag = el.tag
        if tag == "completed":
            if not _REF.issuperset(el.keys()):
                self.attrs(el, _REF)
            if len(el):
                self.children(el, ())
            ref = self.required(el, "ref")
            self._site(el, ref, kind)
            return Completed(ref)
        if tag == "message":
            if not _A_NAME.issuperset(el.keys()):
                self.attrs(el, _A_NAME)
            if len(el):
                self.children(el, ())
            return Message(self.required(el, "name"))
        if tag in ("and", "or"):
            if not _NO_NAMES.issuperset(el.keys()):
                self.attrs(el, _NO_NAMES)
            items = tuple(self.expr_list(el, kind))
            return AllOf(items) if tag == "and" else AnyOf(items)
        if tag == "not":
            if not _NO_NAMES.issuperset(el.keys()):
                self.attrs(el, _NO_NAMES)
            items = self.expr_list(el, kind)
            if len(items) != 1:
                self.fail(el, f"<not> takes exactly one expression, not {len(items)}")
            return Not(items[0])
        if tag == "atLeast":
            if not _A_K.issuperset(el.keys()):
                self.attrs(el, _A_K)
            k_text = self.required(el, "k")
            items = tuple(self.expr_list(el, kind))
            try:
                k = int(k_text)
            except ValueError:
                self.fail(el, f"'k' must be a whole number, not {k_text!r}", attr="k")
            if not 0 <= k <= len(items):
                self.fail(el, f"<atLeast k=\"{k}\"> can never hold with {len(items)} expression(s); "
                              f"k must be between 0 and {len(items)}", attr="k")
            return AtLeast(k, items)
        self.fail(el, f"<{tag}> is not an expression")

    def _site(self, el, ref: str, kind: str) -> None:
        if self._sites is not None:
            self._sites.append(RefSite(self._goal or "", ref, kind, el, self.src))

    # -- constraints -------------------------------------------------------------

    def constraints(self, el) -> list:
        if not _NO_NAMES.issuperset(el.keys()):
            self.attrs(el, _NO_NAMES)
        out = []
        kids = self.children(el, CONSTRAINTS)
        if not kids:
            self.problem(el, "<constraint> is empty; give <battery>, <payload> or <time>")
        for k in kids:
            try:
                if len(k):
                    self.children(k, ())
                if k.tag == "battery":
                    if not _A_MIN.issuperset(k.keys()):
                        self.attrs(k, _A_MIN)
                    value = self.number(k, "min", None, None, required=True)
                    if value is not None and not 0 <= value <= 1:
                        self.problem(k, f"battery 'min' is a fraction between 0 and 1, not {value}",
                                     attr="min")
                    out.append(BatteryAbove(value))
                elif k.tag == "payload":
                    if not _A_NAME_HEALTHY.issuperset(k.keys()):
                        self.attrs(k, _A_NAME_HEALTHY)
                    out.append(PayloadHealthy(self.required(k, "name"), bool(self.boolean(k, "healthy", True))))
                else:
                    if not _A_AFTER_BEFORE.issuperset(k.keys()):
                        self.attrs(k, _A_AFTER_BEFORE)
                    after = self.number(k, "after", None, None)
                    before = self.number(k, "before", None, None)
                    if after is None and before is None:
                        self.problem(k, "<time> needs 'after', 'before' or both")
                    elif after is not None and before is not None and after > before:
                        self.problem(k, f"time window is empty: after={format_number(after)} is later "
                                        f"than before={format_number(before)}")
                    out.append(TimeWindow(after, before))
            except _Skip:
                pass
        return out

    # -- operations ---------------------------------------------------------------

    def operation(self, el):
        if not _NO_NAMES.issuperset(el.keys()):
            self.attrs(el, _NO_NAMES)
        kids = self.children(el, OPERATIONS)
        if len(kids) != 1:
            self.fail(el, f"<operation> must contain exactly one of "
                          f"{', '.join('<' + o + '>' for o in OPERATIONS)}, not {len(kids)}")
        op = kids[0]
        return getattr(self, "op_" + op.tag)(op)

    def _coordinate(self, el, refs: list, *, z_default: float | None) -> tuple:
        if not _XYZ.issuperset(el.keys()):
            self.attrs(el, _XYZ)
        if len(el):
            self.children(el, ())
        x = self.number(el, "x", "x", refs, required=True)
        y = self.number(el, "y", "y", refs, required=True)
        z = self.number(el, "z", "z", refs, default=z_default)
        return x, y, z

    def _tolerance(self, el, refs: list, *, heading: bool) -> tuple[float | None, float | None]:
        if not _NO_NAMES.issuperset(el.keys()):
            self.attrs(el, _NO_NAMES)
        position = heading_tol = None
        for k in el:
            tag = k.tag
            if tag == "coordinate":
                position = self.value_element(k, "tolerance_m", refs)
                if position is not None and position <= 0:
                    self.problem(k, f"position tolerance must be positive, not {format_number(position)}")
            elif tag == "heading" and heading:
                heading_tol = self.value_element(k, "heading_tolerance_deg", refs)
            else:
                self.unknown(k, el, ("coordinate", "heading") if heading else ("coordinate",))
        return position, heading_tol

    def op_waypoint(self, el) -> Waypoint:
        if not _WAYPOINT_ATTRS.issuperset(el.keys()):
            self.attrs(el, _WAYPOINT_ATTRS)
        refs: list = []
        coord = None
        speed = heading = altitude = tolerance = heading_tol = None
        altitude_el = None
        request_seen = False
        for k in el:
            tag = k.tag
            if tag == "request":
                request_seen = True
                if not _NO_NAMES.issuperset(k.keys()):
                    self.attrs(k, _NO_NAMES)
                for r in k:
                    rtag = r.tag
                    if rtag == "coordinate":
                        coord = self._coordinate(r, refs, z_default=None)
                    elif rtag == "speed":
                        speed = self.value_element(r, "speed_mps", refs)
                    elif rtag == "heading":
                        heading = self.value_element(r, "heading_deg", refs)
                    elif rtag == "altitude":
                        altitude_el = r
                        altitude = self.value_element(r, "z", refs)
                    else:
                        self.unknown(r, k, ("coordinate", "speed", "heading", "altitude"))
            elif tag == "tolerence":
                tolerance, heading_tol = self._tolerance(k, refs, heading=True)
            else:
                self.unknown(k, el, ("request", "tolerence"))
        if not request_seen:
            self.fail(el, "<waypoint> needs a <request> with a <coordinate x=.. y=.. z=..>")
        if coord is None:
            self.fail(el, "<waypoint> has no coordinate; add <coordinate x=\"..\" y=\"..\" z=\"..\"/> "
                          "inside its <request>")
        x, y, z = coord
        z_mode = "depth"
        if altitude_el is not None:
            if z is not None:
                self.problem(altitude_el, "give either a depth (coordinate z) or an <altitude>, not both")
            z_mode = "altitude"
            z = altitude
        if speed is not None and speed <= 0:
            self.problem(el, f"waypoint speed must be positive, not {format_number(speed)}")
        return _construct(
            Waypoint,
            x=x, y=y, z=z if z is not None else 0.0,
            tolerance_m=tolerance if tolerance is not None else 2.0,
            speed_mps=speed, z_mode=z_mode, heading_deg=heading, heading_tolerance_deg=heading_tol,
            enable=el.get("enable"),
            absolute=None if el.get("absolute") is None else self.boolean(el, "absolute", None),
            local=None if el.get("local") is None else self.boolean(el, "local", None),
            mode=el.get("mode"),
            refs=canonical_refs(Waypoint, refs),
        )

    def op_hold(self, el) -> Hold:
        if not _A_DURATION.issuperset(el.keys()):
            self.attrs(el, _A_DURATION)
        refs: list = []
        if el.get("duration") is None:
            self.fail(el, "<hold> needs a 'duration' attribute (seconds)")
        duration = self.number(el, "duration", "duration_s", refs, required=True)
        x = y = z = tolerance = None
        for k in self.children(el, ("coordinate", "tolerence")):
            if k.tag == "coordinate":
                x, y, z = self._coordinate(k, refs, z_default=None)
            else:
                tolerance, _ = self._tolerance(k, refs, heading=False)
        if duration is not None and duration < 0:
            self.problem(el, f"hold duration must not be negative, not {format_number(duration)}")
        return _construct(Hold, duration_s=duration if duration is not None else 0.0, x=x, y=y, z=z,
                    tolerance_m=tolerance if tolerance is not None else 2.0,
                    refs=canonical_refs(Hold, refs))

    def op_investigate(self, el) -> Investigate:
        if not _A_DURATION.issuperset(el.keys()):
            self.attrs(el, _A_DURATION)
        refs: list = []
        duration = self.number(el, "duration", "duration_s", refs, default=10.0)
        coord = speed = tolerance = None
        for k in self.children(el, ("coordinate", "speed", "tolerence")):
            if k.tag == "coordinate":
                coord = self._coordinate(k, refs, z_default=0.0)
            elif k.tag == "speed":
                speed = self.value_element(k, "speed_mps", refs)
            else:
                tolerance, _ = self._tolerance(k, refs, heading=False)
        if coord is None:
            if not self._in_template:
                self.fail(el, "<investigate> has no <coordinate x=\"..\" y=\"..\" z=\"..\"/>")
            coord = (0.0, 0.0, 0.0)
        if duration is not None and duration < 0:
            self.problem(el, f"investigate duration must not be negative, not {format_number(duration)}")
        return _construct(Investigate, x=coord[0], y=coord[1], z=coord[2],
                          duration_s=duration if duration is not None else 10.0,
                          tolerance_m=tolerance if tolerance is not None else 2.0, speed_mps=speed,
                          refs=canonical_refs(Investigate, refs))

    def op_payload(self, el) -> PayloadSwitch:
        if not _A_NAME_STATE.issuperset(el.keys()):
            self.attrs(el, _A_NAME_STATE)
        if len(el):
            self.children(el, ())
        name = self.required(el, "name")
        state = (el.get("state") or "on").strip().lower()
        if state not in ("on", "off"):
            self.problem(el, f"payload 'state' must be on or off, not {el.get('state')!r}", attr="state")
        return PayloadSwitch(name=name, on=state != "off")


def _construct(cls, **values):
    """``cls(**values)``, without the dataclass ``__init__`` when that is only field assignment.

    A plan of ten thousand goals builds some twenty thousand model objects,
    and the generated ``__init__`` of a frozen dataclass sets each field
    through ``object.__setattr__``: that alone was a sixth of load time.
    Every field must be given; classes with ``__post_init__`` or slots go
    through their constructor as usual.
    """
    names = _FIELD_NAMES.get(cls, False)
    if names is False:
        plain = not hasattr(cls, "__post_init__") and "__slots__" not in cls.__dict__
        names = _FIELD_NAMES[cls] = frozenset(f.name for f in fields(cls)) if plain else None
    if names is None or values.keys() != names:
        return cls(**values)
    obj = object.__new__(cls)
    obj.__dict__.update(values)
    return obj


_FIELD_NAMES: dict[type, frozenset | None] = {}


def _conjunction(items: list):
    if not items:
        return None
    if len(items) == 1:
        return items[0]
    return AllOf(tuple(items))


def canonical_refs(cls, refs: Iterable[tuple[str, str]]) -> tuple[tuple[str, str], ...]:
    """``refs`` in the order of ``cls``'s fields, one per field, so equal plans compare equal."""
    refs = tuple(refs)
    if len(refs) <= 1:
        return refs
    order = _FIELD_ORDER.get(cls)
    if order is None:
        order = _FIELD_ORDER[cls] = {f.name: i for i, f in enumerate(fields(cls))}
    by_field = dict(refs)
    return tuple(sorted(by_field.items(), key=lambda item: order.get(item[0], len(order))))


_FIELD_ORDER: dict[type, dict[str, int]] = {}


# ---------------------------------------------------------------------------
# References: checked at load (a dangling name would silently block a goal).


def reference_problems(plan: Plan, reader: Reader | None = None, file: str | None = None) -> list[Problem]:
    """Dependencies, conditions and targetTemplate attributes that name nothing in the plan."""
    file = file or (reader.src.file if reader else plan.source) or "<plan>"
    problems = []
    names = plan.names()
    known = set(names)
    sites: dict[tuple[str, str], RefSite] = {}
    if reader is not None:
        for s in reader.ref_sites:
            sites.setdefault((s.goal, s.ref), s)
    for goal in plan.goals():
        if goal.dependency is None and goal.condition is None and goal.target_template is None:
            continue
        for kind, expr in (("dependency", goal.dependency), ("condition", goal.condition)):
            for ref in dict.fromkeys(expr_refs(expr)):
                if ref == THIS or ref in known:
                    continue
                site = sites.get((goal.name, ref))
                line, col = site.pos if site else (goal.line or 0, 0)
                problems.append(Problem(file, line, col,
                                        f"{kind} refers to unknown goal '{ref}'{suggest(ref, known)}",
                                        goal.name))
        if goal.target_template is not None and goal.target_template not in plan.templates:
            pos = reader.target_template_pos(goal.name) if reader is not None else None
            line, col = pos if pos else (goal.line or 0, 0)
            listing = ", ".join(sorted(plan.templates)) or "none defined"
            problems.append(Problem(file, line, col,
                                    f"targetTemplate refers to unknown template '{goal.target_template}'"
                                    f"{suggest(goal.target_template, plan.templates)}; templates: {listing}",
                                    goal.name))
    for tname, template in plan.templates.items():
        for ref in dict.fromkeys(expr_refs(template.dependency)):
            if ref != THIS and ref not in known:
                line, col = reader.template_pos(tname) if reader else (0, 0)
                problems.append(Problem(file, line, col,
                                        f"template '{tname}' depends on unknown goal '{ref}'"
                                        f"{suggest(ref, known)}", template.name))
    return problems


# ---------------------------------------------------------------------------
# Public API.


def load_plan(path: str | os.PathLike) -> Plan:
    """Load a plan file, raising :class:`PlanError` (file, line, column, goal) at the first problem."""
    return _load(read_source(path))


def loads_plan(text: str | bytes, source: str = "<string>") -> Plan:
    """Load a plan from XML text; ``source`` names it in error messages."""
    if isinstance(text, str):
        # The text is already decoded: whatever encoding its declaration names, it is now UTF-8.
        text = re.sub(r"^(\s*<\?xml[^>]*?encoding\s*=\s*)([\"'])[^\"']*\2", r"\1\2UTF-8\2", text, count=1)
        data = text.encode("utf-8")
    else:
        data = bytes(text)
    return _load(Source(data, source))


@contextlib.contextmanager
def gc_paused():
    """Pause the cyclic garbage collector while a plan is built.

    Reading a plan allocates hundreds of thousands of objects that all stay
    alive, so every collection the allocations trigger is wasted work, and in
    a process already holding large plans it dominates load time.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _load(src: Source) -> Plan:
    with gc_paused():
        return _load_unpaused(src)


def _load_unpaused(src: Source) -> Plan:
    root, problems = parse_source(src)
    if problems:
        raise problems[0].to_error()
    reader = Reader(src, strict=True)
    plan = reader.read(root)
    if plan is None:  # pragma: no cover - strict mode raises before this
        raise PlanError("the plan has no root goal", file=src.file, line=1, col=1)
    refs = reference_problems(plan, reader)
    if refs:
        raise refs[0].to_error()
    return plan


def dump_plan(plan: Plan) -> str:
    """The plan as XML text that :func:`loads_plan` reads back into an equal plan."""
    root = etree.Element("plan", name=plan.name, version=FORMAT_VERSION)
    if plan.origin is not None:
        lat, lon, *rest = plan.origin
        etree.SubElement(root, "origin", lat=format_number(lat), lon=format_number(lon),
                         alt=format_number(rest[0] if rest else 0.0))
    if plan.constants:
        consts = etree.SubElement(root, "constants")
        for name, value in plan.constants.items():
            etree.SubElement(consts, "constant", name=name, value=format_number(value))
    if plan.templates:
        temps = etree.SubElement(root, "templates")
        for name, goal in plan.templates.items():
            t = etree.SubElement(temps, "template", name=name)
            t.append(_goal_element(goal))
    root.append(_goal_element(plan.root))
    text = etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")
    return text.decode("utf-8")


def save_plan(plan: Plan, path: str | os.PathLike) -> None:
    """Write ``plan`` to ``path`` as XML (atomically: a reader never sees half a plan)."""
    path = os.fspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(dump_plan(plan))
    os.replace(tmp, path)


def _goal_element(goal: Goal):
    el = etree.Element("goal", name=goal.name)
    if goal.priority is not None:
        el.set("priority", str(goal.priority))
    if goal.payloads:
        el.set("payloads", " ".join(sorted(goal.payloads)))
    for attr, flag in (("executionLock", goal.execution_lock), ("completionLock", goal.completion_lock),
                       ("invalidated", goal.invalidated)):
        if flag:
            el.set(attr, "true")
    if goal.target_template is not None:
        el.set("targetTemplate", goal.target_template)
    if goal.description is not None:
        el.set("description", goal.description)
    if goal.dependency is not None:
        dep = etree.SubElement(el, "dependency")
        if isinstance(goal.dependency, Completed):
            dep.set("ref", goal.dependency.ref)
        else:
            dep.append(_expr_element(goal.dependency))
    if goal.condition is not None:
        cond = etree.SubElement(el, "condition")
        items = goal.condition.items if isinstance(goal.condition, AllOf) and len(goal.condition.items) > 1 \
            else (goal.condition,)
        for item in items:
            cond.append(_expr_element(item))
    if goal.constraints:
        con = etree.SubElement(el, "constraint")
        for c in goal.constraints:
            if isinstance(c, BatteryAbove):
                etree.SubElement(con, "battery", min=format_number(c.min_fraction))
            elif isinstance(c, PayloadHealthy):
                etree.SubElement(con, "payload", name=c.name, healthy="true" if c.healthy else "false")
            elif isinstance(c, TimeWindow):
                t = etree.SubElement(con, "time")
                if c.after_s is not None:
                    t.set("after", format_number(c.after_s))
                if c.before_s is not None:
                    t.set("before", format_number(c.before_s))
            else:
                raise PlanError(f"cannot write constraint {c!r}", goal=goal.name)
    if goal.operation is not None:
        op = etree.SubElement(el, "operation")
        op.append(_operation_element(goal.operation, goal.name))
    for child in goal.children:
        el.append(_goal_element(child))
    return el


def _expr_element(expr):
    if isinstance(expr, Completed):
        return etree.Element("completed", ref=expr.ref)
    if isinstance(expr, Message):
        return etree.Element("message", name=expr.name)
    if isinstance(expr, Not):
        el = etree.Element("not")
        el.append(_expr_element(expr.item))
        return el
    if isinstance(expr, (AllOf, AnyOf, AtLeast)):
        if not expr.items:
            raise PlanError(f"cannot write an empty {type(expr).__name__} expression")
        tag = {AllOf: "and", AnyOf: "or", AtLeast: "atLeast"}[type(expr)]
        el = etree.Element(tag)
        if isinstance(expr, AtLeast):
            el.set("k", str(expr.k))
        for item in expr.items:
            el.append(_expr_element(item))
        return el
    raise PlanError(f"cannot write expression {expr!r}")


def _num(op, field: str, value) -> str:
    refs = dict(op.refs)
    return refs[field] if field in refs else format_number(value)


def _value_el(parent, tag: str, op, field: str, value) -> None:
    refs = dict(op.refs)
    if field in refs:
        etree.SubElement(parent, tag, ref=refs[field])
    else:
        etree.SubElement(parent, tag, value=format_number(value))


def _coordinate_el(parent, op, with_z: bool = True):
    c = etree.SubElement(parent, "coordinate", x=_num(op, "x", op.x), y=_num(op, "y", op.y))
    if with_z and op.z is not None:
        c.set("z", _num(op, "z", op.z))
    return c


def _operation_element(op, goal_name: str):
    if isinstance(op, Waypoint):
        el = etree.Element("waypoint")
        for attr in ("enable", "absolute", "local", "mode"):
            value = getattr(op, attr)
            if value is not None:
                el.set(attr, ("true" if value else "false") if isinstance(value, bool) else str(value))
        req = etree.SubElement(el, "request")
        altitude = op.z_mode == "altitude"
        _coordinate_el(req, op, with_z=not altitude)
        if altitude:
            _value_el(req, "altitude", op, "z", op.z)
        if op.speed_mps is not None:
            _value_el(req, "speed", op, "speed_mps", op.speed_mps)
        if op.heading_deg is not None:
            _value_el(req, "heading", op, "heading_deg", op.heading_deg)
        tol = etree.SubElement(el, "tolerence")
        _value_el(tol, "coordinate", op, "tolerance_m", op.tolerance_m)
        if op.heading_tolerance_deg is not None:
            _value_el(tol, "heading", op, "heading_tolerance_deg", op.heading_tolerance_deg)
        return el
    if isinstance(op, Hold):
        el = etree.Element("hold", duration=_num(op, "duration_s", op.duration_s))
        if op.x is not None and op.y is not None:
            _coordinate_el(el, op)
        tol = etree.SubElement(el, "tolerence")
        _value_el(tol, "coordinate", op, "tolerance_m", op.tolerance_m)
        return el
    if isinstance(op, Investigate):
        el = etree.Element("investigate", duration=_num(op, "duration_s", op.duration_s))
        _coordinate_el(el, op)
        if op.speed_mps is not None:
            _value_el(el, "speed", op, "speed_mps", op.speed_mps)
        tol = etree.SubElement(el, "tolerence")
        _value_el(tol, "coordinate", op, "tolerance_m", op.tolerance_m)
        return el
    if isinstance(op, PayloadSwitch):
        return etree.Element("payload", name=op.name, state="on" if op.on else "off")
    raise PlanError(f"cannot write operation {op!r}", goal=goal_name)


def schema_path() -> str:
    """The XML Schema shipped with the package (for editors and external tools)."""
    return os.path.join(os.path.dirname(__file__), "schema", "biimaps.xsd")


def schema_problems(src: Source, root) -> list[Problem]:
    """Problems the XML Schema finds, as a safety net behind the reader's own checks."""
    schema = _schema()
    if schema.validate(root.getroottree()):
        return []
    out = []
    for entry in schema.error_log:
        message = re.sub(r"^Element '([^']*)'(, attribute '([^']*)')?: ", "", entry.message)
        out.append(Problem(src.file, entry.line, 1, f"does not match the plan schema: {message}"))
    return out


_SCHEMA: list = []


def _schema() -> etree.XMLSchema:
    if not _SCHEMA:
        parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
        _SCHEMA.append(etree.XMLSchema(etree.parse(schema_path(), parser)))
    return _SCHEMA[0]

