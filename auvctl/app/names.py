"""The config's names checked before anything heavy: an unknown key or group option is refused
with the nearest valid name, without composing the config.

Composing a config costs ~1 s of CPU (Hydra and OmegaConf's imports, the schemas' registration,
the merges), and a run command forks its tracking process (MLflow) and figure server
(matplotlib) around it. A typo needs none of that: this module reads the names from the YAML
tree (a primary config's defaults list, a group's options, an option's schema) and the schema
dataclasses' fields from the syntax trees of ``auvctl/config/library.py`` and ``app.py``
(importing them would load numpy and OmegaConf). What it read from the package's files is kept
in ``~/.cache/auvctl`` by their mtime and size, so a typo costs about what ``auvctl --help`` does.

It refuses only what composing would refuse. What it cannot decide is left to Hydra, whose
errors get the same suggestions (:func:`auvctl.app.checks.config_error_message`): an override
that adds (``+``), deletes (``~``) or places (``@``) a group option, Hydra's own keys, a key
below a value, a list or a dict, a search path that is not a folder, a value it cannot read.
"""

from __future__ import annotations

import ast
import contextlib
import difflib
import functools
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auvctl.app.errors import BadInput

PACKAGE = Path(__file__).resolve().parents[1]
CONF = PACKAGE / "conf"
# (read together: a command's schema holds the library's)
SCHEMA_SOURCES = (PACKAGE / "config" / "library.py", PACKAGE / "config" / "app.py")
ANY = "Any"  # a field typed Any: a group option chooses its schema (controller)
_KEY = re.compile(r"[A-Za-z_][\w-]*(?:[./][A-Za-z_][\w-]*)*")
_OPTIONS = re.compile(r"[\w-]+(?:/[\w-]+)*(?:,[\w-]+(?:/[\w-]+)*)*")  # an option, or a sweep's simple list
# Hydra's own plugin packages, which add options under hydra/ only
_HYDRA_PLUGINS = re.compile(r"hydra_\w+_(launcher|sweeper)")


def unknown_key(override: str, key: str, candidates: Any) -> str:
    """The one line for a key no config node has: the nearest valid key at its level."""
    parent, _, word = key.rpartition(".")
    close = difflib.get_close_matches(word, sorted(set(candidates) - {word}), n=1, cutoff=0.6)
    hint = f"did you mean '{parent + '.' if parent else ''}{close[0]}'?" if close else \
        "`auvctl config show` lists the keys"
    return f"{override}: unknown key '{key}' ({hint})"


def unknown_option(override: str, group: str, option: str, options: list[str]) -> str:
    """The one line for an option its group does not have: the nearest one and all of them."""
    close = difflib.get_close_matches(option, options, n=1, cutoff=0.6)
    near = f"did you mean '{close[0]}'? " if close else ""
    return (f"{_shortened(override)}: no such option '{_shortened(option)}' in group '{group}' "
            f"({near}available: {', '.join(options) or 'none'})")


def _shortened(text: str, most: int = 80) -> str:
    return text if len(text) <= most else f"{text[:most - 20]}...({len(text)} characters)"


# --- the schema's fields, from its source ------------------------------------------------------

@dataclass(frozen=True)
class Schema:
    """The schema dataclasses as names: each class's fields (the class a field holds, ANY, or
    None for anything else), None for a class whose fields are not all known; and the schemas
    stored in Hydra's ConfigStore, by (group, name)."""

    classes: dict[str, dict[str, str | None] | None]
    stored: dict[tuple[str, str], str]


@functools.cache
def schema(sources: tuple[Path, ...] = SCHEMA_SOURCES) -> Schema:
    facts = _facts(sources, "schema", _read_schema)
    return Schema(facts["classes"], {(group, name): cls for group, name, cls in facts["stored"]})


def _read_schema(sources: tuple[Path, ...]) -> dict[str, Any]:
    tree = ast.Module(body=[node for source in sources for node in ast.parse(source.read_text()).body], type_ignores=[])
    defined = {node.name: node for node in tree.body if isinstance(node, ast.ClassDef)}
    dataclasses = {name for name, node in defined.items() if any(
        ast.unparse(d.func if isinstance(d, ast.Call) else d).rpartition(".")[2] == "dataclass"
        for d in node.decorator_list)}
    classes: dict[str, dict[str, str | None] | None] = {}

    def fields(name: str) -> dict[str, str | None] | None:
        if name not in classes:
            classes[name] = None  # (a cycle stays unknown)
            node, own = defined[name], {}
            inherited: dict[str, str | None] | None = {}
            for base in node.bases:
                base_name = ast.unparse(base)
                base_fields = fields(base_name) if base_name in dataclasses else None
                if base_fields is None:  # fields from elsewhere: unknown
                    inherited = None
                    break
                inherited.update(base_fields)
            for item in node.body:
                if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                    kind = _kind(item.annotation, dataclasses)
                    if kind != "ClassVar":
                        own[item.target.id] = kind
            classes[name] = None if inherited is None else {**inherited, **own}
        return classes[name]

    for name in sorted(dataclasses):
        fields(name)
    return {"classes": classes, "stored": [[*key, cls] for key, cls in _stored(tree).items()]}


def _kind(annotation: ast.expr, dataclasses: set[str]) -> str | None:
    if isinstance(annotation, ast.Constant) and isinstance(annotation.value, str):
        annotation = ast.parse(annotation.value, mode="eval").body
    if isinstance(annotation, ast.Name):
        return annotation.id if annotation.id in dataclasses or annotation.id == ANY else None
    if isinstance(annotation, ast.Subscript) and ast.unparse(annotation.value).rpartition(".")[2] == "ClassVar":
        return "ClassVar"
    return None  # a value, a list, a dict, an optional node: nothing below it is checked here


def _stored(tree: ast.Module) -> dict[tuple[str, str], str]:
    """register_configs' ``cs.store(group=..., name=..., node=...)`` calls, its loops over a
    module-level dict of schemas included."""
    tables = {}
    for node in tree.body:
        target = node.target if isinstance(node, ast.AnnAssign) else (
            node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1 else None)
        if isinstance(target, ast.Name) and isinstance(node.value, ast.Dict) and all(
                isinstance(k, ast.Constant) and isinstance(v, ast.Name)
                for k, v in zip(node.value.keys, node.value.values, strict=True)):
            tables[target.id] = {k.value: v.id for k, v in zip(node.value.keys, node.value.values, strict=True)}
    register = next((node for node in tree.body if isinstance(node, ast.FunctionDef)
                     and node.name == "register_configs"), None)
    stored: dict[tuple[str, str], str] = {}
    if register is None:
        return stored

    def store(call: ast.Call, names: dict[str, tuple[str, str]]) -> None:
        if not (isinstance(call.func, ast.Attribute) and call.func.attr == "store"):
            return
        args = {kw.arg: kw.value for kw in call.keywords}
        group, name, node = args.get("group"), args.get("name"), args.get("node")
        if not isinstance(group, ast.Constant):
            return
        if isinstance(name, ast.Constant) and isinstance(node, ast.Name):
            stored[(group.value, name.value)] = node.id
        elif isinstance(name, ast.Name) and isinstance(node, ast.Name) and name.id in names:
            table, value = names[name.id]
            if value == node.id:
                for key, cls in tables[table].items():
                    stored[(group.value, key)] = cls

    for node in ast.walk(register):
        if isinstance(node, ast.For) and isinstance(node.target, ast.Tuple) and len(node.target.elts) == 2 and (
                isinstance(node.iter, ast.Call) and isinstance(node.iter.func, ast.Attribute)
                and node.iter.func.attr == "items" and isinstance(node.iter.func.value, ast.Name)
                and node.iter.func.value.id in tables and all(isinstance(e, ast.Name) for e in node.target.elts)):
            key, value = (e.id for e in node.target.elts)
            for call in ast.walk(node):
                if isinstance(call, ast.Call):
                    store(call, {key: (node.iter.func.value.id, value)})
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
            store(node.value, {})
    return stored


# --- the YAML tree -----------------------------------------------------------------------------

def _file_facts(path: Path) -> dict[str, Any]:
    """What a config file tells: its defaults list's ``key: value`` entries ('_self_' and other
    plain names left out), and whether it names a ``_target_`` (a user's controller)."""
    return _facts(path, "config", _read_config)


def _read_config(path: Path) -> dict[str, Any]:
    import yaml

    with open(path) as fh:
        data = yaml.load(fh, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    entries = data.get("defaults") if isinstance(data, dict) else None
    defaults = [[str(k), v if v is None or isinstance(v, str) else str(v)] for e in entries
                if isinstance(e, dict) and len(e) == 1 for k, v in e.items()] if isinstance(entries, list) else []
    return {"defaults": defaults, "target": isinstance(data, dict) and "_target_" in data}


def _defaults(path: Path) -> list[tuple[str, Any]]:
    return [tuple(entry) for entry in _file_facts(path)["defaults"]]


# --- what was read, kept between processes -------------------------------------------------------

MEMO_VERSION = 2


def _memo_path() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "auvctl" / f"names-v{MEMO_VERSION}.json"


@functools.cache
def _memo() -> dict[str, Any]:
    """What earlier processes read from the files (the schema's fields, the configs' defaults),
    by path, with the file's mtime and size: a typo is answered without importing PyYAML or
    parsing the schemas' sources (~60 ms). Unreadable or absent: empty."""
    import json

    try:
        with open(_memo_path()) as fh:
            memo = json.load(fh)
    except (OSError, ValueError):
        return {}
    return memo if isinstance(memo, dict) else {}


def _facts(path: Path | tuple[Path, ...], kind: str, read: Any) -> Any:
    """``read(path)``, or what it gave an earlier process for this very file, or files (same mtimes
    and sizes). Only the package's own files are kept (a working folder's runs/conf is read each time)."""
    paths = path if isinstance(path, tuple) else (path,)
    if not all(p.is_relative_to(PACKAGE) for p in paths):
        return read(path)
    stamp = [*(value for p in paths for value in (os.stat(p).st_mtime_ns, os.stat(p).st_size)), kind]
    memo, key = _memo(), os.pathsep.join(map(str, paths))
    entry = memo.get(key)
    if isinstance(entry, list) and len(entry) == 2 and entry[0] == stamp:
        return entry[1]
    value = read(path)
    memo[key] = [stamp, value]
    _save(memo)
    return value


def _save(memo: dict[str, Any]) -> None:
    """Best effort, atomically (two processes may write at once), without the files that are
    gone (another checkout's); a memo that cannot be written only costs the next process the reading."""
    import json
    import tempfile

    path, temporary = _memo_path(), None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=".names-", suffix=".json")
        with os.fdopen(fd, "w") as fh:
            json.dump({key: entry for key, entry in memo.items()
                       if all(os.path.exists(p) for p in key.split(os.pathsep))}, fh)
        os.replace(temporary, path)
    except (OSError, TypeError, ValueError):
        if temporary is not None:
            with contextlib.suppress(OSError):
                os.unlink(temporary)


def _schema_of(path: Path, schemas: Schema) -> dict[str, str | None] | None:
    """The fields of the schema a config file declares (``/schema/...@_here_: name``); None if it
    declares none (a user's ``_target_`` controller) or one this module cannot read."""
    if _file_facts(path)["target"]:
        return None
    for key, value in _defaults(path):
        group, _, package = key.partition("@")
        if group.startswith("/schema") and package == "_here_" and isinstance(value, str):
            cls = schemas.stored.get((group[1:], value))
            return schemas.classes.get(cls) if cls else None
    return None


# --- one command's names -----------------------------------------------------------------------

@dataclass
class _Names:
    """What a command's overrides may name: its root schema's fields, the groups of its defaults
    list (with their default options), and where group options are found."""

    root: dict[str, str | None] | None  # None: the root's fields are not known here
    groups: dict[str, Any]  # group -> its default option (None: none), as the defaults list has it
    dirs: list[Path]  # the config folders of the search path
    complete: bool  # dirs are every place an option can come from (else no option is refused)

    def options(self, group: str) -> list[str]:
        found = set()
        for folder in self.dirs:
            try:
                found.update(p.name[:-5] for p in (folder / group).iterdir() if p.name.endswith(".yaml")
                             and p.is_file())
            except OSError:
                pass
        return sorted(found)

    def files(self, group: str, option: str) -> list[Path]:
        return [folder / group / f"{option}.yaml" for folder in self.dirs
                if _is(Path.is_file, folder / group / f"{option}.yaml")]

    def is_group(self, group: str) -> bool:
        return any(_is(Path.is_dir, folder / group) for folder in self.dirs)


def _is(test: Any, path: Path) -> bool:
    """``test(path)``, False where the path cannot be looked at (a name past the file system's
    limit: ENAMETOOLONG is an OSError pathlib does not swallow)."""
    try:
        return test(path)
    except OSError:
        return False


def _search_dirs(overrides: list[str]) -> tuple[list[Path], bool]:
    """The package's conf/ and the folders of a ``hydra.searchpath=[file://...]`` override; False
    when some option may come from elsewhere (a pkg:// path, a plugin's search path)."""
    dirs, complete = [CONF], True
    for override in overrides:
        key, _, value = override.partition("=")
        if key.lstrip("+~") != "hydra.searchpath":
            continue
        dirs = [CONF]
        entries = [e.strip().strip("'\"") for e in value.strip().removeprefix("[").removesuffix("]").split(",")]
        for entry in filter(None, entries):
            if entry.startswith("file://"):
                dirs.append(Path(entry[7:]))
            else:
                complete = False
    return dirs, complete and not _plugin_search_paths()


@functools.cache
def _plugin_search_paths() -> bool:
    """A Hydra plugin package of another kind than Hydra's launchers and sweepers is installed:
    it may put options of auvctl's groups on the search path."""
    import importlib.util

    spec = importlib.util.find_spec("hydra_plugins")
    if spec is None or not spec.submodule_search_locations:
        return False
    for folder in spec.submodule_search_locations:
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        if any(not name.startswith(("_", ".")) and not _HYDRA_PLUGINS.fullmatch(name.removesuffix(".py"))
               for name in names):
            return True
    return False


def _names(command: str, overrides: list[str]) -> _Names | None:
    primary = CONF / f"{command}.yaml"
    if not primary.is_file():
        return None
    schemas = schema()
    root, groups = None, {}
    for key, value in _defaults(primary):
        group, _, package = key.partition("@")
        if group.startswith("/schema") and package == "_here_" and isinstance(value, str):
            cls = schemas.stored.get((group[1:], value))
            root = schemas.classes.get(cls) if cls else None
        elif not group.startswith(("/", "override ")) and not package and (value is None or isinstance(value, str)):
            groups[group] = value  # (an entry placed elsewhere, controller@controllers.smc, takes no plain override)
    dirs, complete = _search_dirs(overrides)
    return _Names(root, groups, dirs, complete)


# --- the check ---------------------------------------------------------------------------------

# Where work runs was said three ways before the executor group: each old key is refused with its new one
MOVED = {"hydra/launcher": "executor=local|ray|slurm|local_submitit (N jobs at once here: --jobs N, executor.jobs=N)",
         "hydra.launcher": "executor.* (executor.jobs, executor.submitit.*, executor.ray.*)",
         "eval.executor": "executor=ray|slurm|local_submitit (the executor group)",
         "eval.submitit": "executor.submitit.* (with executor=slurm or local_submitit)",
         "tune.executor": "executor=ray (the executor group)"}


def check_names(command: str, overrides: list[str]) -> None:
    """Refuse, as BadInput, the first override that names a key or a group option the command's
    config does not have, with the nearest valid name. Whatever cannot be decided without
    composing is let through (composing decides it)."""
    for override in overrides:
        key = override.lstrip("+~").partition("=")[0]
        moved = next((new for old, new in MOVED.items() if key == old or key.startswith(f"{old}.")), None)
        if moved:
            raise BadInput(f"{_shortened(override)}: where work runs is the executor group now: {moved}")
    names = _names(command, overrides)
    if names is None:
        return
    chosen, uncertain = _choices(names, overrides)
    for override in overrides:
        message = _check_override(override, names, chosen, uncertain)
        if message:
            raise BadInput(message)


def group_of(override: str) -> str:
    """The group (or key) an override names: ``+controller@controllers.x=smc`` -> controller."""
    return override.lstrip("+~").partition("=")[0].partition("@")[0]


def root_names(command: str, overrides: list[str]) -> list[str]:
    """What a command's config may name at its root: its fields and its groups."""
    found = _names(command, overrides)
    return [] if found is None else [*(found.root or ()), *found.groups]


def keys_at(command: str, key: str, overrides: Sequence[str] = ()) -> set[str] | None:
    """The keys below ``key`` ('' for the root) that the command's overrides may name, as this
    module sees them; None where it leaves the decision to composing."""
    names = _names(command, list(overrides))
    if names is None or names.root is None:
        return None
    fields: dict[str, str | None] | None = names.root
    parts = key.split(".") if key else []
    for i, part in enumerate(parts):
        if fields is None or part not in fields:
            return None
        fields = _fields_of(fields[part], part if i == 0 else None, names, *_choices(names, list(overrides)))
    return None if fields is None else set(fields)


def _choices(names: _Names, overrides: list[str]) -> tuple[dict[str, set[str]], set[str]]:
    """The options the overrides choose, by group; the groups whose option they add, delete or
    place elsewhere (what those hold is left to composing)."""
    uncertain = {group_of(o) for o in overrides if o.startswith(("+", "~")) or "@" in o.partition("=")[0]}
    chosen: dict[str, set[str]] = {}
    for override in overrides:
        key, sep, value = override.partition("=")
        if sep and key in names.groups and _OPTIONS.fullmatch(value):
            chosen.setdefault(key, set()).update(value.split(","))
    return chosen, uncertain


def _check_override(override: str, names: _Names, chosen: dict[str, set[str]], uncertain: set[str]) -> str | None:
    key, sep, value = override.partition("=")
    if not sep or key.startswith(("+", "~")) or not _KEY.fullmatch(key) or key.split(".")[0].split("/")[0] == "hydra":
        return None
    if "/" in key:  # a group inside a group's option (env/reward=tradeoff)
        return _check_option(override, key, value, names) if "." not in key and names.is_group(key) else None
    first, *rest = key.split(".")
    if not rest and first in names.groups:
        return _check_option(override, first, value, names)
    if names.root is None:
        return None
    if first not in names.root:
        if first in names.groups:
            return None  # a key under a group that holds no field (experiment.x=1): Hydra says what
        return unknown_key(override, first, [*names.root, *names.groups])
    fields: dict[str, str | None] | None = names.root
    path = first
    kind = fields[first]
    for part in rest:
        fields = _fields_of(kind, first if path == first else None, names, chosen, uncertain)
        if fields is None:
            return None
        if part not in fields:
            return unknown_key(override, f"{path}.{part}", fields)
        kind = fields[part]
        path = f"{path}.{part}"
    return None


def _fields_of(kind: str | None, group: str | None, names: _Names, chosen: dict[str, set[str]],
               uncertain: set[str]) -> dict[str, str | None] | None:
    """The fields below a field of ``kind``; None when they are not known here. A root field typed
    Any that a group fills (controller) has the fields of every option it may hold."""
    schemas = schema()
    if kind is None:
        return None
    if kind != ANY:
        return schemas.classes.get(kind)
    if group is None or group not in names.groups or group in uncertain or not names.complete:
        return None
    options = set(chosen.get(group) or ({names.groups[group]} if names.groups[group] else ()))
    for preset in chosen.get("experiment") or ({names.groups["experiment"]} if names.groups.get("experiment")
                                               else set()):
        for path in names.files("experiment", preset):
            for entry, option in _defaults(path):
                if entry.removeprefix("override ").strip().lstrip("/") == group:
                    options.add(option)
    union: dict[str, str | None] = {}
    for option in options:
        files = names.files(group, option) if isinstance(option, str) else []
        if not files:
            return None
        for path in files:
            fields = _schema_of(path, schemas)
            if fields is None:
                return None
            for name, sub in fields.items():
                union[name] = sub if union.get(name, sub) == sub else None
    return union or None


def _check_option(override: str, group: str, value: str, names: _Names) -> str | None:
    if not names.complete or not _OPTIONS.fullmatch(value):
        return None
    for option in value.split(","):
        if option not in ("null", "None") and not names.files(group, option):
            return unknown_option(override, group, option, names.options(group))
    return None
