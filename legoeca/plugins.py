"""The one loader of assemblers and correctors: built-in names, ``module:attr``, entry points.

A spec is resolved, in this order, as

1. a built-in name of its kind (``default`` for assemblers; see ``legoeca-bench list``);
2. ``module:attr`` (``attr`` may be dotted): an importable object;
3. the name of an entry point in the kind's group (``legoeca.assemblers``,
   ``legoeca.correctors``, ``legoeca.trainers``) of an installed package.

One calling convention (docs/ARCHITECTURE.md, "Plug-ins"): the object found is either a
factory called with one :class:`PluginEnv` (a class whose ``__init__`` takes the env works),
or a ready instance (anything with the kind's method that is not a class). So an assembler
that works in ``legoeca generate --assembler`` works in ``legoeca-bench --assembler`` too.
Specs, not objects, travel to parallel workers, which resolve them again, so plug-ins need
not be picklable. Every failure is a one-line error naming the kind and the spec.
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .errors import UserError
from .parts import Catalog

#: What a plug-in's author uses (docs/reference/public-api.md); the loader's other names
#: (`Kind`, `find`, `build`, `check_options`, ...) serve the two CLIs.
__all__ = ["Option", "PluginEnv", "boolean", "declared_options", "option_values"]


@dataclass(frozen=True)
class PluginEnv:
    """What a plug-in gets when it is built: a renderer sized like the manual images (``None``
    in some tests), the part catalog and that image size. No data, no ground truth."""

    renderer: Any
    catalog: Catalog
    image_size: int
    #: the run's plug-in options, checked against the plug-in's declaration (`Option`)
    options: Mapping[str, Any] = field(default_factory=dict)


_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def boolean(text: str) -> bool:
    """An option value read as a yes/no (1/0, true/false, yes/no, on/off)."""
    word = text.strip().lower()
    if word in _TRUE or word in _FALSE:
        return word in _TRUE
    raise ValueError(f"{text!r} is not yes/no")


@dataclass(frozen=True)
class Option:
    """One option a plug-in declares next to its factory (``factory.OPTIONS``), given as
    ``-o NAME=VALUE``: read with ``type`` (str, int, float, :func:`boolean`, …), then checked
    against ``choices`` or the closed range ``bounds``. ``default`` is what the plug-in uses
    when the option is not given (it is not written into the run's record)."""

    name: str
    type: Callable[[str], Any] = str
    default: Any = None
    help: str = ""
    choices: tuple[str, ...] = ()
    bounds: tuple[float, float] | None = None
    required: bool = False

    def parse(self, text: str) -> Any:
        """The value of ``text``; ValueError says why it is not one."""
        if self.choices and text not in self.choices:
            raise ValueError(f"{text!r} is not one of {', '.join(self.choices)}")
        try:
            value = self.type(text)
        except (TypeError, ValueError) as exc:
            name = getattr(self.type, "__name__", "value")
            raise ValueError(f"{text!r} is not a {name} ({exc})") from None
        if self.bounds is not None and not self.bounds[0] <= value <= self.bounds[1]:
            raise ValueError(f"{text!r} is not in {self.bounds[0]:g}-{self.bounds[1]:g}")
        return value

    def describe(self) -> str:
        """One line for listings: name, type or choices, default, help."""
        kind = "|".join(self.choices) or getattr(self.type, "__name__", "value")
        if self.bounds is not None:
            kind += f" {self.bounds[0]:g}-{self.bounds[1]:g}"
        if self.required:
            default = "required"
        else:
            default = "optional" if self.default is None else f"default {self.default}"
        return f"{self.name}={kind} ({default}): {self.help}"


def declared_options(plugin: Any) -> tuple[Option, ...]:
    """The options a factory or instance declares (its ``OPTIONS``; none if it has none)."""
    return tuple(getattr(plugin, "OPTIONS", ()))


def parse_pairs(pairs: Sequence[str], error: type[UserError] = UserError) -> dict[str, str]:
    """``-o KEY=VALUE`` arguments as a dict; a malformed or repeated key is one line."""
    out: dict[str, str] = {}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        key = key.strip()
        if not eq or not key:
            raise error(f"-o {pair!r}: expected KEY=VALUE")
        if key in out:
            raise error(f"-o {key}: given twice")
        out[key] = value
    return out


def check_options(kind: Kind, spec: str, plugin: Any, given: Mapping[str, str]) -> dict:
    """The given options read and checked against what ``plugin`` declares, in one place: an
    unknown key, a bad value or a missing required one is a one-line error naming the
    plug-in and the option. Then the plug-in's ``resolve_options(options)`` hook, if any,
    fills in what it resolves before the run (so the run's record says what was used)."""
    declared = {o.name: o for o in declared_options(plugin)}
    out = {}
    for key, text in given.items():
        if key not in declared:
            known = ", ".join(declared) if declared else "none"
            raise kind.error(f"{kind.what} {spec!r}: unknown option {key!r} (its options: {known})")
        try:
            out[key] = declared[key].parse(text)
        except ValueError as exc:
            raise kind.error(f"{kind.what} {spec!r}: option {key!r}: {exc}") from None
    for option in declared.values():
        if option.required and option.name not in out:
            raise kind.error(f"{kind.what} {spec!r}: option {option.name!r} is required")
    hook = getattr(plugin, "resolve_options", None)
    return dict(hook(out)) if callable(hook) else out


def option_values(declared: Sequence[Option], options: Mapping[str, Any]) -> dict[str, Any]:
    """What a plug-in reads: every declared option, its given value or its default."""
    return {o.name: options.get(o.name, o.default) for o in declared}


@dataclass(frozen=True)
class Builtin:
    """A built-in plug-in: where its factory lives and one line saying what it is for."""

    target: str
    summary: str


@dataclass(frozen=True)
class Kind:
    """A kind of plug-in: how messages name it (the option that takes it), its entry-point
    group, required method, built-ins, and the error class its failures raise."""

    what: str
    group: str
    method: str
    builtins: Mapping[str, Builtin]
    error: type[UserError] = UserError


def default_assembler(env: PluginEnv) -> Any:
    """The built-in training-free assembler (docs/models/default-assembler.md), drawing with the
    env's renderer."""
    from .assemblers.default import DefaultAssembler

    return DefaultAssembler(renderer=env.renderer)


ASSEMBLERS = Kind(
    "--assembler",
    "legoeca.assemblers",
    "assemble",
    {
        "default": Builtin(
            "legoeca.plugins:default_assembler",
            "training-free: template matching on the noisy image, then stud lifting",
        )
    },
)


def entry_points(kind: Kind) -> dict[str, importlib.metadata.EntryPoint]:
    """Installed plug-ins of a kind (its entry-point group), by name."""
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=kind.group)}


def known_names(kind: Kind) -> list[str]:
    """Built-in names first, then the installed plug-ins, for messages and listings."""
    return list(kind.builtins) + sorted(set(entry_points(kind)) - set(kind.builtins))


def describe(kind: Kind) -> list[tuple[str, str]]:
    """(name, one-line summary) of every known plug-in of a kind (its options: `options_of`).
    An installed plug-in's summary is the ``SUMMARY`` it declares (loading it), else where it
    lives."""
    rows = [(name, b.summary) for name, b in kind.builtins.items()]
    for name, ep in sorted(entry_points(kind).items()):
        if name not in kind.builtins:
            summary = getattr(find(kind, name), "SUMMARY", None)
            if not isinstance(summary, str) or not summary:
                summary = f"plug-in {ep.value}"
            rows.append((name, summary))
    return rows


def options_of(kind: Kind, name: str) -> tuple[Option, ...]:
    """The options a known plug-in declares (loading its factory), for listings."""
    return declared_options(find(kind, name))


def load_object(kind: Kind, target: str) -> Any:
    """Import ``module:attr`` (dotted attr allowed); a failure is a one-line error."""
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise kind.error(f"{kind.what} {target!r}: expected module:attr")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise kind.error(f"{kind.what} {target!r}: cannot import {module_name!r} ({exc})") from exc
    for piece in attr.split("."):
        try:
            obj = getattr(obj, piece)
        except AttributeError:
            raise kind.error(f"{kind.what} {target!r}: {module_name} has no {attr!r}") from None
    return obj


def find(kind: Kind, spec: str) -> Any:
    """The factory or instance a spec names; an unknown name lists the known ones."""
    if spec in kind.builtins:
        return load_object(kind, kind.builtins[spec].target)
    if ":" in spec:
        return load_object(kind, spec)
    eps = entry_points(kind)
    if spec in eps:
        try:
            return eps[spec].load()
        except Exception as exc:
            raise kind.error(
                f"{kind.what} {spec!r}: its entry point failed to load ({exc})"
            ) from exc
    raise kind.error(
        f"unknown {kind.what} {spec!r}; known: {', '.join(known_names(kind))} (or module:attr)"
    )


def build(kind: Kind, spec: Any, env: PluginEnv) -> Any:
    """The plug-in a spec names (or ``spec`` itself when it is already a factory or an
    instance), built with ``factory(env)`` and checked to have the kind's method."""
    obj = find(kind, spec) if isinstance(spec, str) else spec
    label = spec if isinstance(spec, str) else getattr(obj, "__name__", type(obj).__name__)
    if isinstance(obj, type) or not hasattr(obj, kind.method):
        if not callable(obj):
            raise kind.error(f"{kind.what} {label!r} is neither a factory nor an instance")
        try:
            obj = obj(env)
        except Exception as exc:
            raise kind.error(
                f"{kind.what} {label!r}: factory(env) failed ({type(exc).__name__}: {exc})"
            ) from exc
    if not callable(getattr(obj, kind.method, None)):
        raise kind.error(f"{kind.what} {label!r} has no {kind.method}() method")
    return obj


def name_of(plugin: Any) -> str:
    """The name a plug-in calls itself (its ``name``), else its class name, for messages."""
    name = getattr(plugin, "name", None)
    return name if isinstance(name, str) else type(plugin).__name__
