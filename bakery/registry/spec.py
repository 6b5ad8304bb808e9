"""The pieces an operation is declared with: parameters, input slots, rules, outputs.

An :class:`OpSpec` is the one declaration of an operation. The CLI command's
options, recipe validation, ``bakery schema``, the runner's dispatch, the
plan, the depfile, the duplicate-output check and the command pages of the
manual are all derived from it (see :mod:`bakery.registry`).

Validation raises :class:`ParamError`, a usage error (exit 2) that knows the
parameter it is about, so recipes can point at the key (file:line:column,
exit 3) and the CLI can name the option.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from bakery.errors import UsageError, named, spell

#: The largest integer a float parameter takes (float's largest finite value).
MAX_FLOAT_INT = int(1.7976931348623157e308)

REQUIRED = object()
"""The default of a parameter that must be given."""

#: What an output file holds; its golden metric, the ``--format`` choices and the checks
#: of what it may be written as follow from it (:mod:`bakery.regress`).
KINDS = {
    "normal": "tangent-space normal map: unit vectors (integer files store (n + 1) / 2)",
    "object-normal": "object-space normal map: unit vectors in the mesh's axes",
    "signed": "signed data (heights, positions, curvature) as stored",
    "data": "data in 0..1 (occlusion, thickness, masks, lookup tables)",
    "colour": "a picture or colour texture (sRGB in integer files)",
    "radiance": "linear radiance (environments, cube maps; sRGB in integer files)",
    "mesh": "a mesh file",
    "json": "a JSON document of numbers",
}


class ParamError(UsageError):
    """A parameter value (or a combination of them) is not allowed.

    ``param`` names the parameter (or input slot) the message is about, for
    the recipe's file:line:column and the CLI's option name. ``message`` reads on
    its own (``size: -3 is out of range [1, 16384]``); ``detail`` is the same
    without the parameter's name (``-3 is out of range [1, 16384]``), for where
    a label in front names it (the CLI's ``--size: ...``), so each message names
    the parameter once. Without ``detail`` the message is shown as is there too.
    Other parameters are :func:`~bakery.errors.named` in the texts; :meth:`spell_names` lets
    the front end spell them (a recipe's keys by default).
    """

    def __init__(self, param: str | None, message: str, *, hint: str | None = None,
                 detail: str | None = None):
        super().__init__(message, hint=hint)
        self.param = param
        self._detail = message if detail is None else detail
        self.detail = spell(self._detail)

    def spell_names(self, spelling: Callable[[str], str]) -> None:
        """Name the parameters in the message, hint and detail as ``spelling(name)``."""
        super().spell_names(spelling)
        self.detail = spell(self._detail, spelling)


class OutputParamError(ParamError):
    """A rule about an output path (extension, format) is broken: exit 6 on the command line."""

    exit_code = 6
    kind = "output error"


@dataclass(frozen=True)
class Param:
    """One parameter of an op.

    ``name`` is the recipe key and the bake function's keyword; the CLI
    option is ``--`` + the name with dashes. ``type`` is ``float``, ``int``,
    ``bool`` or ``str``. ``nullable``: None is allowed (then the default
    ``None`` means what ``default_text`` says). ``parse`` is a value rule
    from :mod:`bakery.values` (raises ValueError). ``writes``: the value is
    the path of a further output file (relative to the recipe folder in a
    recipe), holding ``kind`` (a key of :data:`KINDS`). ``aliases`` are older
    names still accepted, with a deprecation warning (:attr:`OpSpec.renamed`).
    ``mapping``: a recipe may give a mapping instead of text (checked by ``parse``).
    ``sequence``: a recipe may give a list of values of this type instead of comma-separated
    text (``udim_tiles: [1001, 1002]``); the value is then that text (``"1001,1002"``).
    """

    name: str
    type: type
    default: object = REQUIRED
    help: str = ""
    choices: tuple[str, ...] | None = None
    min: float | None = None
    max: float | None = None
    unit: str = ""
    nullable: bool = False
    parse: Callable | None = None
    writes: bool = False
    default_text: str | None = None
    kind: str | None = None
    aliases: tuple[str, ...] = ()
    mapping: bool = False
    sequence: type | None = None

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def shown_default(self) -> str:
        """The default as the docs and ``--help`` show it."""
        if self.required:
            return "required"
        if self.default_text is not None:
            return self.default_text
        if self.default is None:
            return "off"
        if self.type is bool:
            return "on" if self.default else "off"
        return str(self.default)

    def error(self, detail: str, hint: str | None = None) -> ParamError:
        """A :class:`ParamError` about this parameter's value: ``detail`` says what is wrong
        without naming the parameter (``-3 is out of range [1, 16384]``)."""
        return ParamError(self.name, f"{self.name}: {detail}", hint=hint, detail=detail)

    def _joined(self, items) -> str:
        """A recipe's list for a :attr:`sequence` parameter as its comma-separated text, each
        item of the type (a bool is no int), at least one."""
        if not items:
            raise self.error("is an empty list: give at least one value")
        what = {int: "whole numbers", float: "numbers"}.get(self.sequence, "text")
        for item in items:
            if not isinstance(item, self.sequence) or isinstance(item, bool):
                raise self.error(f"must list {what}, not {type(item).__name__} ({item!r})")
        return ",".join(str(item) for item in items)

    def check(self, value):
        """The value, coerced to the parameter's type, or :class:`ParamError`."""
        if value is None:
            if self.nullable or self.default is None:
                return None
            raise self.error("needs a value")
        if self.sequence is not None and isinstance(value, (list, tuple)):
            value = self._joined(value)
        t = self.type
        if self.mapping and isinstance(value, dict):
            t = dict
        if t is float and isinstance(value, int) and not isinstance(value, bool):
            if abs(value) > MAX_FLOAT_INT:   # float() would raise OverflowError
                raise self.error(f"an integer of {len(str(abs(value)))} digits is beyond "
                                 "the range of a float")
            value = float(value)
        if t is str and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = str(value)   # depth: 8, compression: 1 (YAML reads them as numbers)
        if not isinstance(value, t) or (t is not bool and isinstance(value, bool)):
            raise self.error(f"must be {t.__name__}, not {type(value).__name__} ({value!r})",
                             hint="write true or false (YAML 1.2: yes, no, on and off are "
                                  "text)" if t is bool and isinstance(value, str) else None)
        if t is float and not math.isfinite(value):
            raise self.error(f"must be finite, not {value}")
        if t is str and "\0" in value:
            raise self.error("contains a NUL character")
        if self.choices and value not in self.choices:
            from bakery.values import did_you_mean

            raise self.error(f"must be one of {', '.join(self.choices)}, not '{value}'",
                             hint=did_you_mean(value, self.choices))
        if (self.min is not None and value < self.min) or \
                (self.max is not None and value > self.max):
            raise self.error(f"{value} is out of range [{self.min:g}, {self.max:g}]" +
                             (f" {self.unit}" if self.unit else ""))
        if self.parse is not None:
            try:
                self.parse(value)
            except ValueError as exc:   # its message says what is wrong with the value
                raise self.error(str(exc), hint=getattr(exc, "hint", None)) from None
        return value


@dataclass(frozen=True)
class Slot:
    """An input of an op: a file (CLI) or an input/product name (recipe).

    ``kind`` is ``image``, ``mesh`` or ``cube``. On the command line a slot
    is a positional argument (``positional``) or an option ``--name``.
    ``aliases``: older recipe keys (and option names) still accepted, with a
    deprecation warning. ``pick`` makes a channel slot: the parameter (declared among the
    op's) that holds which channel of the source is read, or a constant in its place; the
    slot's value may then be written ``SOURCE[:CHANNEL][:invert]`` or a number, which
    :meth:`OpSpec.split_picks` splits into the slot's source and that parameter.
    ``udim``: with the op's ``udim_tiles``, a file name holding ``<UDIM>`` stands for one
    file per tile (:meth:`OpSpec.slot_files`); ``"may"``: without the token the one file
    serves every tile, ``"must"``: the name must hold it. Empty: the slot is one file.
    """

    name: str
    kind: str
    required: bool = True
    help: str = ""
    positional: bool = True
    aliases: tuple[str, ...] = ()
    pick: str | None = None
    udim: str = ""

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    @property
    def metavar(self) -> str:
        return self.name.upper()


@dataclass(frozen=True)
class Rule:
    """A rule tying parameters (and inputs, and the output path) together.

    ``check(params, inputs, output)`` returns an error message, or None when
    the combination is fine; ``params`` are the full (defaulted) values,
    ``inputs`` the set of slots given, ``output`` the main output path.
    ``about`` is the parameter (or slot) the message points at. ``labelled``: the message
    reads after the parameter's name (``must be even, not 3``), which a recipe puts in
    front (``width: must be even, not 3``) and the command line labels (``--width: ...``).
    """

    about: str
    check: Callable[[dict, set, Path], str | None]
    hint: str | None = None
    error: type = ParamError
    labelled: bool = False


@dataclass(frozen=True)
class Example:
    """A worked example of an op: a shell ``command`` (run from the project's root on the
    shipped inputs under ``recipes/demo/``, writing under ``out/``) and what it ``makes``,
    in one sentence. The same examples end the command's ``--help``, fill its docs page,
    and run in the test suite."""

    command: str
    makes: str


@dataclass(frozen=True)
class MipFamily:
    """Output files ``{stem}_mip1{ext}``, ``{stem}_mip2{ext}``, ... whose count is known only
    when the input has been read (normal-map mips)."""

    base: Path

    def matches(self, path: Path) -> bool:
        from bakery.values import mip_base

        return mip_base(path) == self.base

    def __str__(self) -> str:
        return str(self.base.with_name(f"{self.base.stem}_mipN{self.base.suffix}"))

    def present(self, listing=None) -> list[Path]:
        """The family's level files on disk now (links included): files a write of the
        family replaces, so they are checked as outputs are. ``listing(folder)`` gives a
        folder's names (a caller checking many families passes a cached one)."""
        from bakery.values import mip_base

        folder = self.base.parent
        try:
            names = listing(folder) if listing else os.listdir(folder)
        except OSError:
            return []
        prefix = self.base.stem + "_mip"
        return [folder / n for n in sorted(names)
                if n.startswith(prefix) and mip_base(folder / n) == self.base]


def choice_output(choice: str) -> str:
    """The parameter naming the file a further choice is written to: ``ao`` ->
    ``ao_output``, ``bent-normal`` -> ``bent_normal_output`` (``transfer --map``)."""
    return choice.replace("-", "_") + "_output"


def _only_output(output: Path, params: dict) -> list:
    return [output]


class OpParams:
    """Base of every op's parameters object: one frozen dataclass per op, made from its
    declaration (:attr:`OpSpec.params_type`), holding every parameter's checked value.

    The registry validates once and hands the object down whole; bakes and ops read its
    attributes and never check them again. Pickled as its op's name and values."""

    op: str = ""

    def values(self) -> dict:
        """``{parameter: value}`` of every parameter."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def __reduce__(self):
        return (_params_of, (self.op, self.values()))


def _params_of(op: str, values: dict) -> OpParams:
    return _op_by_name(op).params_type(**values)


@dataclass(frozen=True)
class OpSpec:
    """One operation: what it reads, its parameters and rules, what it writes, what runs it.

    ``run`` is ``"module:function"``, imported only when the op runs; the
    function is called as ``function(params, output=..., SLOT=path, ...)`` with
    the op's :class:`OpParams` object and every slot as a keyword.
    ``outputs(output, params)`` lists every file the op will write (paths,
    or a :class:`MipFamily` where the count depends on the input), the
    ``writes`` parameters included. ``kind`` says what the main output holds (a
    key of :data:`KINDS`, or a function of the parameters); each ``writes``
    parameter declares its own. ``command`` is the CLI command; where several
    ops share one command, ``mode`` is ``(option, value)`` choosing this op
    (``bakery normal --space object``). ``aliases`` are older op names still
    accepted with a deprecation warning. ``examples`` are its worked :class:`Example`
    commands. ``version`` enters the content keys:
    raise it when the op's output bytes change. ``implied(given)`` returns parameter values
    that those given imply (an engine preset's green sign): they apply where the caller set
    none, so an explicit value always wins.
    """

    name: str
    summary: str
    slots: tuple[Slot, ...]
    params: tuple[Param, ...]
    run: str
    output_help: str
    kind: str | Callable[[dict], str] = "data"
    outputs: Callable[[Path, dict], list] = _only_output
    rules: tuple[Rule, ...] = ()
    version: int = 1
    command: str = ""
    mode: tuple[str, str] | None = None
    aliases: tuple[str, ...] = ()
    examples: tuple[Example, ...] = ()
    implied: Callable[[dict], dict] | None = None

    @functools.cached_property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    @functools.cached_property
    def params_type(self) -> type:
        """The op's frozen parameters dataclass (``NormalParams`` for ``normal``)."""
        title = "".join(w.capitalize() for w in self.name.split("_")) + "Params"
        cls = dataclasses.make_dataclass(
            title, [(p.name, object) for p in self.params], bases=(OpParams,), frozen=True,
            namespace={"op": self.name, "__doc__": f"The parameters of op '{self.name}' "
                       f"({self.summary}); see :data:`bakery.registry.ops.OPS`."})
        cls.__module__ = __name__
        return cls

    def parameters(self, **given) -> OpParams:
        """The parameters object from values given by name (each checked, the others their
        defaults); the rules tying parameters to inputs and outputs are :meth:`validate`'s.
        For library callers and tests: ``OPS["normal"].parameters(scale=2.0)``."""
        return self.params_type(**self._checked(given))

    def _checked(self, given: dict) -> dict:
        unknown = set(given) - set(self.param_names)
        if unknown:
            name = min(unknown)
            raise ParamError(name, f"op '{self.name}' has no parameter '{name}'")
        if self.implied is not None:
            given = {**self.implied(given), **given}
        values = {}
        for p in self.params:
            if p.name in given:
                values[p.name] = p.check(given[p.name])
            elif p.required:
                raise ParamError(p.name, f"op '{self.name}' needs parameter '{p.name}'",
                                 detail=f"a value is required (op '{self.name}' has no "
                                        "default)")
            else:
                values[p.name] = p.default
        return values

    @functools.cached_property
    def renamed(self) -> dict[str, str]:
        """Older parameter and slot names -> their names now."""
        return {old: item.name for item in self.params + self.slots for old in item.aliases}

    def split_picks(self, inputs: dict, params: dict) -> tuple[dict, dict]:
        """``(inputs, params)`` with each channel slot's value (:attr:`Slot.pick`) written
        ``SOURCE[:CHANNEL][:invert]`` or as a number split: the source stays the slot's
        (None for a number), the channel, ``invert`` or the number goes to the slot's pick
        parameter. A pick given both ways is refused (:class:`ParamError` about the slot)."""
        from bakery.values import split_pick

        inputs, params = dict(inputs), dict(params)
        for s in self.slots:
            if s.pick is None or inputs.get(s.name) is None:
                continue
            try:
                source, pick = split_pick(inputs[s.name])
            except ValueError as exc:
                raise ParamError(s.name, f"{s.name}: {exc}", detail=str(exc)) from None
            inputs[s.name] = source
            if pick is not None:
                param = next(p for p in self.params if p.name == s.pick)
                try:
                    pick = param.check(pick)
                except ParamError as exc:
                    raise ParamError(s.name, f"{s.name}: {exc.detail}", hint=exc.hint,
                                     detail=exc.detail) from None
                if params.get(s.pick) is not None:
                    raise ParamError(s.name, f"{s.name}: its channel is given twice (in "
                                     f"{s.name} and in {named(s.pick)})", detail="its channel "
                                     f"is given twice (here and in {named(s.pick)})")
                params[s.pick] = pick
        return inputs, params

    def output_kind(self, params: dict) -> str:
        """What the main output holds, for ``params`` (a key of :data:`KINDS`)."""
        return self.kind(params) if callable(self.kind) else self.kind

    def choice_outputs(self, param: Param) -> bool:
        """Whether every choice ``C`` of ``param`` has a parameter :func:`choice_output`
        ``(C)`` naming a further file (``transfer``'s ``map``: ``--map NAME=FILE``)."""
        return bool(param.choices) and all(choice_output(c) in self.param_names
                                           for c in param.choices)

    def validate(self, given: dict, inputs: set, output: Path) -> dict:
        """Every parameter's value (given or default), all rules checked, or ParamError.

        ``given`` holds the parameters the user set; unknown names are refused.
        """
        values = self._checked(given)
        for s in self.slots:
            if s.required and s.name not in inputs:
                raise ParamError(s.name, f"op '{self.name}' needs input '{s.name}'")
        output = output if isinstance(output, Path) else Path(output)
        for rule in self.rules:
            message = rule.check(values, inputs, output)
            if message:
                raise rule.error(rule.about, f"{rule.about}: {message}" if rule.labelled
                                 else message, hint=rule.hint, detail=message)
        return values

    def output_files(self, output: Path, params: dict) -> list:
        """Every file this op writes for ``output`` and ``params`` (paths and mip families)."""
        return self.outputs(output if isinstance(output, Path) else Path(output), params)

    def function(self) -> Callable:
        module, _, name = self.run.partition(":")
        return getattr(importlib.import_module(module), name)

    def __reduce__(self):
        # pickled by name (parallel workers): the declaration holds functions
        return (_op_by_name, (self.name,))

    def slot_files(self, slot: str, path, params: dict) -> list[Path]:
        """The files input ``slot`` given as ``path`` reads: one per tile of ``udim_tiles``
        (``<UDIM>`` replaced by the tile number, in tile order) where the slot takes tiles
        (:attr:`Slot.udim`) and ``path`` holds the token; else ``path`` itself."""
        from bakery.values import UDIM_TOKEN, parse_udim_tiles, udim_path

        path = Path(path)
        tiled = next(s for s in self.slots if s.name == slot).udim
        if not (tiled and params.get("udim_tiles") and UDIM_TOKEN in str(path)):
            return [path]
        return [udim_path(path, tile) for tile in parse_udim_tiles(params["udim_tiles"])]

    def check_slot_tiles(self, inputs: dict, params: dict) -> None:
        """Refuse (:class:`ParamError` about the slot) a slot's file holding ``<UDIM>``
        without ``udim_tiles``, and a :attr:`Slot.udim` ``"must"`` slot's file without the
        token when ``udim_tiles`` is given."""
        from bakery.values import UDIM_TOKEN

        for s in self.slots:
            path = inputs.get(s.name)
            if not s.udim or path is None:
                continue
            holds = UDIM_TOKEN in str(path)
            if holds and not params.get("udim_tiles"):
                message = (f"{path} holds {UDIM_TOKEN}: list the tiles it stands for in "
                           f"{named('udim_tiles')} (e.g. 1001,1002)")
            elif not holds and params.get("udim_tiles") and s.udim == "must":
                message = (f"{path} needs {UDIM_TOKEN} in its name: with "
                           f"{named('udim_tiles')} one file is read per tile "
                           f"(e.g. object.{UDIM_TOKEN}{Path(path).suffix})")
            else:
                continue
            raise ParamError(s.name, f"{s.name}: {message}", detail=message)

    def read_files(self, inputs: dict, params: dict) -> dict[str, Path]:
        """Every file the op reads, labelled: the slots' files (each tile's of a UDIM slot,
        :meth:`slot_files`), and a cube's face files where the cube is given as ``CUBE``
        with ``CUBE_px.ext`` ... beside it."""
        reads = {}
        for s in self.slots:
            path = inputs.get(s.name)
            if path is None:
                continue
            path = Path(path)
            for one in self.slot_files(s.name, path, params):
                reads[f"input {s.metavar} {one}"] = one
            if s.kind == "cube" and not path.exists():
                from bakery.values import face_path, parse_face_names

                for face in parse_face_names(params.get("face_names")):
                    face_file = face_path(path, face)
                    reads[f"input {s.metavar} face {face_file}"] = face_file
        return reads

    def check_paths(self, output, inputs: dict, params: dict,
                    also_writes: dict | None = None) -> None:
        """Refuse, before any work, a write onto a file the op reads and two writes onto one
        file (mip levels, faces, sidecars and ``also_writes`` such as a report included),
        whatever the spelling: links and hard links are one file (the rule of
        :mod:`bakery.io.paths`). :class:`ParamError`."""
        from bakery.io.files import check_path_text
        from bakery.io.paths import Claims

        outputs = self.output_files(Path(output), params)
        # (label, file or mip family, owner): a family's levels on disk are its own files
        writes: list[tuple[str, object, int]] = [(f"output {item}", item, i)
                                                 for i, item in enumerate(outputs)]
        writes += [(f"output {level}", level, i) for i, item in enumerate(outputs)
                   if isinstance(item, MipFamily) for level in item.present()]
        writes += [(f"{label} {path}", Path(path), len(writes) + i)
                   for i, (label, path) in enumerate((also_writes or {}).items())
                   if path is not None and str(path) != "-"]
        reads = self.read_files(inputs, params)
        for label, path in list(reads.items()) + [(w, p) for w, p, _ in writes
                                                  if not isinstance(p, MipFamily)]:
            try:
                check_path_text(str(path), label.split(" ")[0])
            except UsageError as exc:
                raise ParamError("output" if label.startswith("output") else None,
                                 exc.message, hint=exc.hint) from None
        claims = Claims()
        for label, path in reads.items():
            claims.read(path, label)
        owners = {owner: (label, item) for label, item, owner in reversed(writes)}
        for label, item, owner in writes:
            about = "output" if label.startswith("output") else None
            family = isinstance(item, MipFamily)
            clash = claims.write_family(item, owner) if family else claims.write(item, owner)
            if clash is None:
                continue
            if clash.read and family:
                raise ParamError("output", f"a mip level of {item.base} would overwrite the "
                                 f"{clash.other}", hint="choose another output name")
            if clash.read:
                raise ParamError(about, f"the {label} would overwrite the {clash.other}",
                                 hint="write to another file; bakery never replaces what it reads")
            other, other_item = owners[clash.other]
            if clash.mip and family != isinstance(other_item, MipFamily):
                base, hit = (item.base, other) if family else (other_item.base, label)
                raise ParamError("output", f"a mip level of {base} would overwrite the {hit}",
                                 hint="choose another output name")
            raise ParamError(about, f"the {label} and the {other} are one file",
                             hint="give each output its own path")

    def __call__(self, *, output, inputs: dict, params: dict, also_writes: dict | None = None):
        """Validate, check the paths, and run: ``inputs`` maps slots to paths, ``params`` the
        values set; ``also_writes`` names further files the caller writes (a report)."""
        values = self.validate(params, {k for k, v in inputs.items() if v is not None}, output)
        self.check_slot_tiles(inputs, values)
        self.check_paths(output, inputs, values, also_writes)
        paths = {s.name: inputs.get(s.name) for s in self.slots}
        return self.function()(self.params_type(**values), output=Path(output), **paths)


def _op_by_name(name: str) -> OpSpec:
    from bakery.registry.ops import OPS

    return OPS[name]
