"""The plant FMU in a Python process: the one adapter between the rig and fmpy.

Every FMI call goes through :class:`Plant`, which names variables rather than value
references, collects the FMU's log messages and turns a bad status into a
:class:`PlantError` that carries them.
"""

from __future__ import annotations

import contextlib
import ctypes
import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Integer,
    fmi2Real,
    fmi2ValueReference,
    fmi2Warning,
)

from common.errors import RigError

Value = float | int | bool

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


class PlantError(RigError):
    """The plant FMU refused a call or returned a bad status."""


@dataclass(frozen=True)
class _VarRef:
    name: str
    type: str
    value_reference: int
    causality: str
    unit: str | None = None


@dataclass
class _LogBook:
    messages: list[str] = field(default_factory=list)

    def last(self, count: int = 5) -> str:
        return "; ".join(self.messages[-count:])


def _make_callbacks(log: _LogBook) -> tuple[fmi2CallbackFunctions, list[Any]]:
    """FMI callbacks whose logger appends to ``log``; keep the returned refs alive."""
    libc = ctypes.CDLL(None)
    calloc = libc.calloc
    calloc.restype = ctypes.c_void_p
    calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
    free = libc.free
    free.argtypes = [ctypes.c_void_p]
    free.restype = None

    def logger(env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        text = message.decode("utf-8", "replace") if message else ""
        log.messages.append(f"[{label}] {text}")

    callbacks = fmi2CallbackFunctions()
    keep = [
        fmi2CallbackLoggerTYPE(logger),
        fmi2CallbackAllocateMemoryTYPE(calloc),
        fmi2CallbackFreeMemoryTYPE(free),
    ]
    callbacks.logger, callbacks.allocateMemory, callbacks.freeMemory = keep
    # fmpy's native proxy formats the printf-style message before it reaches Python.
    from fmpy.logging import addLoggerProxy

    addLoggerProxy(ctypes.byref(callbacks))
    return callbacks, keep


def fmu_guid(fmu_path: Path) -> str:
    """The GUID of the FMU at ``fmu_path`` (its model description's)."""
    return str(read_model_description(str(fmu_path)).guid)


class _Getter:
    """One fmi2GetReal/Integer/Boolean for a fixed list of value references.

    fmpy workaround (the one seam for it): fmpy's ``getReal`` builds two ctypes arrays
    and a list at every call, and its ``_call`` looks the function up by name; the rig
    reads the same ~50 names at every 2 ms row and every request, so here the arrays
    are made once and the C function is called directly, its status checked as fmpy's
    ``_call`` checks it (above warning: FMICallException). With an fmpy call logger
    set, fmpy's own path is taken (it logs each call).
    """

    _C: ClassVar[dict[str, tuple[str, str, Any]]] = {
        "Real": ("getReal", "fmi2GetReal", fmi2Real),
        "Integer": ("getInteger", "fmi2GetInteger", fmi2Integer),
        "Boolean": ("getBoolean", "fmi2GetBoolean", fmi2Boolean),
    }

    def __init__(self, fmu: Any, type_name: str, vrs: list[int], refs: list[_VarRef]) -> None:
        self.method, self._c_name, c_type = self._C[type_name]
        self.names = [r.name for r in refs]
        self._fmu = fmu
        self._vrs = list(vrs)
        self._boolean = type_name == "Boolean"
        self._vr_array = (fmi2ValueReference * len(vrs))(*vrs)
        self._values = (c_type * len(vrs))()

    def read(self) -> list[Value]:
        fmu = self._fmu
        if fmu.fmiCallLogger is not None:
            values: list[Value] = getattr(fmu, self.method)(self._vrs)
        else:
            status = fmu._functions[self._c_name](
                fmu.component, self._vr_array, len(self._vrs), self._values
            )
            if status > fmi2Warning:
                raise FMICallException(function=self._c_name, status=status)
            values = self._values[:]  # a list of Python numbers, as list() gives, faster
        if self._boolean:
            # fmpy returns fmi2Boolean as the C int it is: a Boolean is a bool here
            # (the truth trace stores it as one)
            return [bool(v) for v in values]
        return values


class _GetPlan:
    """How :meth:`Plant.get` reads one list of names: its getters (one per type, each in
    the order asked) and where each name's value lies in their values put end to end.
    ``order`` is None when that is the order asked already (``names``: the getters'
    names end to end); a repeated name keeps its first place, as a dict of the names
    would."""

    def __init__(self, key: tuple[str, ...], getters: list[_Getter]) -> None:
        self.getters = getters
        self.names = tuple(name for getter in getters for name in getter.names)
        first: dict[str, int] = {}
        for position, name in enumerate(self.names):
            first.setdefault(name, position)
        self.order: list[int] | None = [first[name] for name in key]
        if self.names == key:
            self.order = None


class Plant:
    """One instance of the ConveyorPlant FMU, initialized and ready to step.

    ``parameters`` maps FMU parameter names to values; unknown names raise PlantError, and
    so do values the FMU refuses (its message names the parameter). Use as a context
    manager or call :meth:`close`.
    """

    def __init__(
        self,
        fmu_path: Path,
        *,
        parameters: Mapping[str, Value] | None = None,
        inputs: Mapping[str, Value] | None = None,
        instance_name: str = "plant",
    ) -> None:
        self.fmu_path = Path(fmu_path)
        self._log = _LogBook()
        self._get_plans: dict[tuple[str, ...], _GetPlan] = {}
        description = read_model_description(str(self.fmu_path))
        self._vars: dict[str, _VarRef] = {
            v.name: _VarRef(v.name, v.type, v.valueReference, v.causality, v.unit)
            for v in description.modelVariables
        }
        self._unzip_dir = Path(tempfile.mkdtemp(prefix="plant-fmu-"))
        extract(str(self.fmu_path), str(self._unzip_dir))
        self._callbacks, self._keep = _make_callbacks(self._log)
        self._fmu = FMU2Slave(
            guid=description.guid,
            unzipDirectory=str(self._unzip_dir),
            modelIdentifier=description.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self._instantiated = False
        self.time_s = 0.0
        try:
            self._call("instantiate", callbacks=self._callbacks)
            self._instantiated = True
            self._call("setupExperiment", startTime=0.0)
            self._call("enterInitializationMode")
            self.set(parameters or {}, allow={"parameter"})
            self.set(inputs or {}, allow={"input"})
            self._call("exitInitializationMode")
        except BaseException:
            self.close()
            raise

    # ---- the choke point
    def _call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        try:
            return getattr(self._fmu, method)(*args, **kwargs)
        except FMICallException as exc:
            detail = self._log.last() or "no message from the FMU"
            raise PlantError(f"{self.fmu_path.name}: {method} failed: {detail}") from exc
        except Exception as exc:  # fmpy raises plain Exception from instantiate
            detail = self._log.last() or str(exc)
            raise PlantError(f"{self.fmu_path.name}: {method} failed: {detail}") from exc

    def _refs(self, names: Iterable[str]) -> list[_VarRef]:
        refs = []
        for name in names:
            ref = self._vars.get(name)
            if ref is None:
                raise PlantError(f"the plant has no variable {name!r}")
            refs.append(ref)
        return refs

    def set(self, values: Mapping[str, Value], *, allow: set[str] | None = None) -> None:
        """Set variables by name (inputs at any time, parameters before initialization)."""
        by_type: dict[str, tuple[list[int], list[Value]]] = {}
        for ref, value in zip(self._refs(values), values.values(), strict=True):
            if allow is not None and ref.causality not in allow:
                raise PlantError(
                    f"{ref.name} is a {ref.causality}, expected one of {sorted(allow)}"
                )
            vrs, vals = by_type.setdefault(ref.type, ([], []))
            vrs.append(ref.value_reference)
            vals.append(value)
        for type_name, (vrs, vals) in by_type.items():
            if type_name == "Real":
                self._call("setReal", vrs, [float(v) for v in vals])
            elif type_name == "Integer":
                self._call("setInteger", vrs, [int(v) for v in vals])
            else:
                self._call("setBoolean", vrs, [bool(v) for v in vals])

    def get(self, names: Sequence[str]) -> dict[str, Value]:
        """Current values by name."""
        key = tuple(names)
        plan = self._get_plans.get(key)
        if plan is None:
            # Grouped by type once per name list: the rig reads the same ~50 names every
            # ticker row and at every request.
            refs = self._refs(key)
            getters = [
                _Getter(self._fmu, type_name, [r.value_reference for r in chosen], chosen)
                for type_name in ("Real", "Integer", "Boolean")
                if (chosen := [r for r in refs if r.type == type_name])
            ]
            plan = self._get_plans[key] = _GetPlan(key, getters)
        values: list[Value] = []
        for getter in plan.getters:
            try:
                values += getter.read()
            except FMICallException as exc:
                detail = self._log.last() or "no message from the FMU"
                raise PlantError(f"{self.fmu_path.name}: {getter.method} failed: {detail}") from exc
        if plan.order is None:
            return dict(zip(plan.names, values, strict=True))
        return dict(zip(key, [values[i] for i in plan.order], strict=True))

    def units(self, names: Iterable[str]) -> dict[str, str | None]:
        """The model description's unit of each variable (None: it declares none, as
        for counts and flags). Raises PlantError for an unknown name."""
        return {ref.name: ref.unit for ref in self._refs(names)}

    def step(self, step_s: float) -> None:
        """Advance the plant by ``step_s`` seconds (the FMU subdivides at its internal step)."""
        if step_s < 0:
            raise PlantError(f"cannot step the plant backwards ({step_s} s)")
        self._call("doStep", currentCommunicationPoint=self.time_s, communicationStepSize=step_s)
        self.time_s += step_s

    def advance_to(self, time_s: float) -> None:
        """Advance the plant to absolute plant time ``time_s`` (no-op if already there)."""
        if time_s > self.time_s:
            self.step(time_s - self.time_s)

    def snapshot(self) -> bytes:
        """The FMU's complete state (fmi2SerializeFMUstate) and the plant time."""
        state = self._call("getFMUstate")
        try:
            data = self._call("serializeFMUstate", state)
        finally:
            self._call("freeFMUstate", state)
        return np.float64(self.time_s).tobytes() + bytes(data)

    def restore(self, snapshot: bytes) -> None:
        """Return to a state taken with :meth:`snapshot`."""
        time_s = float(np.frombuffer(snapshot[:8], dtype=np.float64)[0])
        state = self._call("deSerializeFMUstate", snapshot[8:])
        try:
            self._call("setFMUstate", state)
        finally:
            self._call("freeFMUstate", state)
        self.time_s = time_s

    def close(self) -> None:
        if self._instantiated:
            self._instantiated = False
            # terminate after a failed initialization: nothing to end
            with contextlib.suppress(FMICallException):
                self._fmu.terminate()
            self._fmu.freeInstance()
        shutil.rmtree(self._unzip_dir, ignore_errors=True)

    def __enter__(self) -> Plant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
