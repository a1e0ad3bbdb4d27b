"""A user's own controller, named by ``_target_`` in a composed config and built with Hydra's instantiate.

The contract (docs/extending.md): ``_target_`` names a :class:`~auvctl.control.Controller`
subclass or a function returning a Controller. It is called with the config's own keys as
keyword arguments (all but ``_target_``, ``name`` and ``model``) plus what the engine provides,
for each one its signature names (all three where it takes ``**kwargs``):

- ``model``: the :class:`~auvctl.vehicle.AUV` the controller may assume: the plant's, or the
  config's own ``model`` vehicle (a mismatch study); a :class:`SlidingModeController`
  subclass, which the compiled kernel runs, gets its ``VehicleModel`` as the built-in laws do;
- ``dt``: the control step ``sim.dt`` [s];
- ``disturbance``: the scenario's tau_d(t) (a callable
  :class:`~auvctl.scenario.disturbance.SinusoidalDisturbance`), what feeding it forward would use.

Only a config that Hydra composed from the user's own tree (``runs/conf``, a search path they
set, command-line overrides) reaches here: nothing auvctl reads from a store or a file it was
handed (policy files, checkpoints, a run's config.yaml) is ever instantiated.
"""

from __future__ import annotations

import importlib
import inspect
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from auvctl.config.library import TARGET_KEY, build_vehicle
from auvctl.control.base import Controller
from auvctl.control.sliding_mode import SlidingModeController
from auvctl.errors import ConfigError

# Keys of the config auvctl reads and does not pass on: the controller's label and its own vehicle.
OWN_KEYS = (TARGET_KEY, "name", "model")
# Hydra's instantiate options: not parameters of the target.
INSTANTIATE_KEYS = ("_recursive_", "_convert_", "_partial_", "_args_")


def locate(path: str) -> Any:
    """The object at a dotted path: the longest prefix that is a module, then its attributes.

    (Not ``hydra.utils.get_object``: it logs each failure on top of raising it, and a
    refusal is one line.) ModuleNotFoundError or AttributeError if nothing is there; any other
    error importing the user's module propagates as it is.
    """
    parts = path.split(".")
    missing: ModuleNotFoundError | None = None
    for i in range(len(parts) - 1, 0, -1):
        name = ".".join(parts[:i])
        try:
            found = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name is None or not (name == exc.name or name.startswith(exc.name + ".")):
                raise  # the module is there but imports something that is not
            missing = exc  # this prefix is no module: try a shorter one
            continue
        for attr in parts[i:]:
            found = getattr(found, attr)
        return found
    assert missing is not None
    raise missing


def _stdlib(module: str) -> bool:
    root = module.partition(".")[0]
    return root == "builtins" or root in sys.stdlib_module_names


def _python_owns(target: Any, path: str) -> str | None:
    """What makes ``target`` (at ``path``) Python's own, or None: "a function of <module>" of the
    standard library, or a path through a dunder attribute. Nothing there
    builds an auvctl Controller, and calling it may act (``builtins.open`` truncates a file,
    ``shutil.copyfile`` copies one): such a target is refused before it is called. Asked of the
    module ``path`` is found in, of where the object was defined, and of what a bound method is
    bound to (``sys.path.append``, ``builtins.open.__call__`` have no module of their own)."""
    if any(part.startswith("__") for part in path.split(".")):  # (__call__, __init__, __class__: a way around)
        return "reached through a dunder attribute"
    seen = target
    for _ in range(8):  # (a method-wrapper's __self__ is the function it wraps, and so on)
        module = getattr(seen, "__module__", None)
        if isinstance(module, str) and _stdlib(module):
            return f"a function of {module}, Python's own"
        owner = getattr(seen, "__self__", None)
        if owner is None or owner is seen:
            break
        if not hasattr(owner, "__module__") or isinstance(owner, type(sys)):
            name = str(getattr(owner, "__name__", type(owner).__module__))
            return f"a function of {name}, Python's own" if _stdlib(name) else None
        if _stdlib(type(owner).__module__) and not callable(owner):  # a method of a list, a file, ...
            return f"a method of a {type(owner).__name__}, Python's own"
        seen = owner
    where = _module_of(path)
    return f"a function of {where}, Python's own" if where is not None and _stdlib(where) else None


def _module_of(path: str) -> str | None:
    """The longest prefix of ``path`` that is an imported module (what :func:`locate` imported)."""
    parts = path.split(".")
    for i in range(len(parts) - 1, 0, -1):
        if ".".join(parts[:i]) in sys.modules:
            return ".".join(parts[:i])
    return None


def _check_targets(where: str, value: Any) -> None:
    """Each nested ``_target_`` of a controller's parameters (instantiate calls them first): one of
    the standard library's is refused before anything is called."""
    if isinstance(value, Mapping):
        if TARGET_KEY in value:
            path = str(value[TARGET_KEY])
            try:
                target = locate(path)
            except Exception as exc:  # noqa: BLE001 - instantiate would fail on it: say so here, in one line
                raise ConfigError(f"{where}.{TARGET_KEY}", path, f"does not import ({exc})") from exc
            if (why := _python_owns(target, path)) is not None:
                raise ConfigError(f"{where}.{TARGET_KEY}", path, f"is {why}: auvctl calls no standard-library "
                                                               "function from a config")
        for name, item in value.items():
            if name != TARGET_KEY:
                _check_targets(f"{where}.{name}", item)
    elif isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        for i, item in enumerate(value):
            _check_targets(f"{where}[{i}]", item)


def _signature(target: Any) -> inspect.Signature | None:
    try:
        return inspect.signature(target)
    except (TypeError, ValueError):  # a builtin without one: pass everything, let the call say
        return None


def _engine_arguments(target: Any, signature: inspect.Signature | None, vehicle: Any, dt: float,
                      disturbance: Any) -> dict[str, Any]:
    """What the engine provides, for each argument the target's signature names."""
    compiled = isinstance(target, type) and issubclass(target, SlidingModeController)
    provided = {"model": vehicle.model if compiled else vehicle, "dt": dt, "disturbance": disturbance}
    if signature is None or any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values()):
        return provided
    return {k: v for k, v in provided.items() if k in signature.parameters}


def _check_parameters(key: str, path: str, signature: inspect.Signature | None, params: dict[str, Any],
                      provided: dict[str, Any]) -> None:
    """The config's keys against the target's signature, before the call: a key it does not take,
    or a parameter it needs that neither the config nor auvctl gives, is named."""
    if signature is None:
        return
    accepts = {name for name, p in signature.parameters.items()
               if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    takes_any = any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values())
    for name, value in params.items():
        if name not in INSTANTIATE_KEYS and not takes_any and name not in accepts:
            taken = ", ".join(sorted(accepts - set(provided))) or "none"
            raise ConfigError(f"{key}.{name}", value, f"is not a parameter of {path} (its parameters: {taken})")
    missing = [name for name, p in signature.parameters.items()
               if p.default is p.empty and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
               and name not in params and name not in provided]
    if missing:
        raise ConfigError(key, path, f"needs {', '.join(missing)}: set {', '.join(f'{key}.{m}' for m in missing)}")


def build_user_controller(node: Mapping[str, Any], scenario: Any, key: str = "controller") -> Controller:
    """The Controller a user's config (``_target_``) describes, on this scenario; ConfigError,
    naming ``key`` and the offending entry, for a target that does not import, is no Controller,
    takes other parameters, or fails to build."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    path = str(node[TARGET_KEY])
    where = f"{key}.{TARGET_KEY}"
    try:
        target = locate(path)
    except (ModuleNotFoundError, AttributeError) as exc:
        raise ConfigError(where, path, f"does not import ({exc}); a module of your own must be importable: "
                                       "installed, or on PYTHONPATH") from exc
    except Exception as exc:  # noqa: BLE001 - the user's module failed to import: name it, keep the cause
        raise ConfigError(where, path, f"importing it raised {type(exc).__name__}: {exc}") from exc
    if isinstance(target, type) and not issubclass(target, Controller):
        raise ConfigError(where, path, "is a class but not an auvctl.control.Controller: subclass it "
                                       "(reset, command, applied)")
    if not callable(target):
        raise ConfigError(where, path, f"must name a Controller subclass or a function returning one, "
                                       f"not a {type(target).__name__}")
    if not isinstance(target, type) and (why := _python_owns(target, path)) is not None:
        raise ConfigError(where, path, f"is {why}, which returns no Controller: "
                                       "it is not called (name a Controller subclass or a function of yours)")
    signature = _signature(target)
    returns = signature.return_annotation if signature is not None else inspect.Signature.empty
    if (returns is not inspect.Signature.empty and isinstance(returns, type) and not isinstance(target, type)
            and not issubclass(returns, Controller)):
        raise ConfigError(where, path, f"is annotated to return a {returns.__name__}, not an "
                                       "auvctl.control.Controller: it is not called")
    vehicle = scenario.plant if node.get("model") is None else build_vehicle(node["model"], key=f"{key}.model")
    params = {k: v for k, v in node.items() if k not in OWN_KEYS}
    _check_targets(key, params)
    provided = _engine_arguments(target, signature, vehicle, scenario.dt, scenario.disturbance)
    _check_parameters(key, path, signature, params, provided)
    # The config's own keys through instantiate (nested _target_s built, lists and dicts plain
    # unless it sets _convert_), the engine's objects straight to the call: instantiate would
    # merge them into an OmegaConf node first, turning a VehicleModel (a tuple) into a list.
    options = {"_partial_": True, **({} if "_convert_" in params else {"_convert_": "all"})}
    try:
        controller = instantiate({TARGET_KEY: path, **params}, **options)(**provided)
    except Exception as exc:  # noqa: BLE001 - the user's constructor refused its config: one line, cause kept
        cause = exc.__cause__ if isinstance(exc, InstantiationException) and exc.__cause__ else exc
        text = (str(cause).splitlines() or [""])[0]
        raise ConfigError(key, path, f"building it raised {type(cause).__name__}: {text}") from exc
    if not isinstance(controller, Controller):
        raise ConfigError(where, path, f"returned a {type(controller).__name__}, not an auvctl.control.Controller")
    if isinstance(controller, SlidingModeController) and type(controller).command is not SlidingModeController.command:
        raise ConfigError(where, path, "overrides command() of a SlidingModeController, which the compiled kernel "
                                       "never calls: subclass auvctl.control.Controller instead")
    return controller
