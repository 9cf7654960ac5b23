"""libbondgraph from Python: bond-graph models in the .bg language, their causality, state
equations and exports, simulation with SUNDIALS, modes, frequency response and random-road RMS.

The same library and parser as the command-line tool ``bgsim``, called the same way, so the
numbers are the command line's (docs/python.md)::

    import bondgraph
    car = bondgraph.load("models/tutorial/quarter_car_road.bg", parameters={"v": "90 [km/h]"})
    run = car.simulate(t_end=1.0)
    run["body_acc"], run.units["body_acc"]          # numpy array, "m/s^2"
    car.modes()[0].frequency_hz
    car.rms(road_class="B", weighting="wk")

Errors in a model raise :class:`ModelError` with every diagnostic located (file, line, column).
"""

from __future__ import annotations

import os as _os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as _np

__all__ = [
    "load", "loads", "Model", "Equations", "Diagnostic", "Error", "ModelError", "SolverError",
    "Causality", "LinearModel", "SimulationResult", "Mode", "Modes", "FrequencyResponse",
    "RmsResult", "comfort_reaction", "__version__", "version_info",
]


# --- diagnostics and errors ------------------------------------------------------------------

@dataclass(frozen=True)
class Diagnostic:
    """One message about a model, as a compiler's: where, how severe, what."""

    severity: str          #: "error", "warning" or "note"
    message: str           #: one line, without the location
    file: str              #: the file as the model was named ("" when built in code)
    line: int              #: 1-based; 0 when unknown
    column: int            #: 1-based; 0 when unknown
    notes: Tuple["Diagnostic", ...] = ()
    text: str = ""         #: as bgsim prints it: "file:line:col: error: ...", source line, caret

    def __str__(self) -> str:
        return self.text.rstrip("\n") if self.text else f"{self.location}: {self.severity}: {self.message}"

    @property
    def location(self) -> str:
        """"file:line:col" (or as much of it as is known)."""
        if not self.line:
            return self.file
        return f"{self.file}:{self.line}:{self.column}"


class Error(Exception):
    """Bad input the library refused: a name that is not there, an analysis that does not apply."""


class ModelError(Error):
    """A model that cannot be read, checked or derived. Carries every error found.

    ``diagnostics`` lists them (:class:`Diagnostic`); ``file``, ``line``, ``column`` and
    ``message`` are the first one's. ``str(error)`` is the text bgsim prints, with the source
    line and a caret under the column.
    """

    def __init__(self, diagnostics: List[Diagnostic]):
        self.diagnostics = list(diagnostics)
        first = self.diagnostics[0] if self.diagnostics else Diagnostic("error", "model error", "", 0, 0)
        self.file, self.line, self.column, self.message = first.file, first.line, first.column, first.message
        super().__init__("\n".join(str(d) for d in self.diagnostics))


class SolverError(Error):
    """A solver that failed during a run; ``result`` keeps the rows up to the failure."""

    def __init__(self, message: str, result: "SimulationResult"):
        super().__init__(message)
        self.message = message
        self.result = result


# --- results ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Causality:
    """The outcome of causality assignment (``bgsim check``)."""

    classification: str            #: "integral", "derivative", "algebraic loop" or "conflict"
    num_states: int
    integral_storage: List[str]    #: the storage elements that hold the states, in state order
    derivative_storage: List[str]  #: one sentence per storage element in derivative causality
    algebraic_loops: List[str]
    conflicts: List[str]
    diagnostics: List[Diagnostic]  #: conflicts as errors; derivative causality, loops as warnings
    text: str                      #: the table of bonds, as bgsim demo prints it

    @property
    def ok(self) -> bool:
        """No conflicts: state equations exist."""
        return not self.conflicts

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True)
class LinearModel:
    """x' = A x + B u + F u', y = C x + D u + G u' as numpy arrays, with the names of the rows
    and columns. For a nonlinear model, the linearisation about ``operating_point``."""

    A: _np.ndarray
    B: _np.ndarray
    C: _np.ndarray
    D: _np.ndarray
    F: _np.ndarray
    G: _np.ndarray
    states: List[str]
    inputs: List[str]
    outputs: List[str]
    nonlinear_outputs: List[str] = field(default_factory=list)
    operating_point: Optional[Dict[str, Any]] = None  #: None for a model linear already


@dataclass(frozen=True)
class SimulationResult:
    """A run: ``time`` [s] and one column per recorded output or state.

    ``result["name"]`` is a column as a numpy array; ``result.columns`` all of them as a dict
    (with ``"t"``); ``result.units`` their SI units ("" where the model's units do not say).
    """

    time: _np.ndarray
    names: List[str]
    values: _np.ndarray  #: rows x columns, in ``names`` order
    units: Dict[str, str]
    ok: bool
    message: str
    t_reached: float
    statistics: Dict[str, Any]
    warnings: List[Diagnostic]

    def __getitem__(self, name: str) -> _np.ndarray:
        if name == "t":
            return self.time
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no column '{name}'; columns are: t, {', '.join(self.names)}") from None

    def __contains__(self, name: str) -> bool:
        return name == "t" or name in self.names

    @property
    def columns(self) -> Dict[str, _np.ndarray]:
        """``{"t": time, name: column, ...}`` in column order."""
        out = {"t": self.time}
        for k, name in enumerate(self.names):
            out[name] = self.values[:, k]
        return out

    def label(self, name: str) -> str:
        """"name [unit]", for an axis."""
        unit = self.units.get(name, "")
        return f"{name} [{unit}]" if unit else name


@dataclass(frozen=True)
class Mode:
    """One eigenvalue of A (of a complex pair, the one with Im > 0), as ``bgsim modes`` lists it."""

    eigenvalue: complex        #: [1/s]
    frequency_hz: float        #: natural frequency |lambda| / 2 pi
    damped_frequency_hz: float  #: Im lambda / 2 pi; 0 for a real eigenvalue
    damping_ratio: float       #: -Re lambda / |lambda|
    oscillatory: bool
    dominant_state: str        #: by stored energy where the model defines it
    vector: _np.ndarray        #: right eigenvector over the states, largest component 1
    shape: Dict[str, float]    #: at the outputs named *.disp, largest 1 (empty without them)


@dataclass(frozen=True)
class Modes:
    """The modes (nonzero eigenvalues by frequency) and the zero eigenvalues apart."""

    modes: List[Mode]
    zero_modes: List[Mode]
    states: List[str]
    operating_point: Optional[Dict[str, Any]] = None

    def __len__(self) -> int:
        return len(self.modes)

    def __getitem__(self, k: int) -> Mode:
        return self.modes[k]

    def __iter__(self):
        return iter(self.modes)

    @property
    def frequencies_hz(self) -> _np.ndarray:
        return _np.array([m.frequency_hz for m in self.modes])

    @property
    def eigenvalues(self) -> _np.ndarray:
        return _np.array([m.eigenvalue for m in self.modes])


@dataclass(frozen=True)
class FrequencyResponse:
    """H(j 2 pi f) from one input to the outputs (``bgsim response``): complex, and as magnitude
    and phase in degrees (unwrapped)."""

    input: str
    frequency_hz: _np.ndarray
    H: Dict[str, _np.ndarray]
    magnitude: Dict[str, _np.ndarray]
    phase_deg: Dict[str, _np.ndarray]
    operating_point: Optional[Dict[str, Any]] = None


@dataclass(frozen=True)
class RmsResult:
    """The stationary RMS of the outputs on the model's ISO 8608 road (``bgsim rms``)."""

    rms: Dict[str, float]
    road: Dict[str, Any]  #: class, convention, gd_n0_m3, speed_m_s, band_cycles_per_m, band_hz
    method: str
    weighting: str
    comfort: Dict[str, str]  #: ISO 2631-1 reactions of the weighted *.acc outputs
    psd_frequencies: _np.ndarray
    psd: Dict[str, _np.ndarray]  #: one-sided PSDs at psd_frequencies, when asked for
    other_inputs: List[str]      #: inputs not driven by the road (they move the mean only)
    operating_point: Optional[Dict[str, Any]] = None

    def __getitem__(self, name: str) -> float:
        return self.rms[name]


# --- the compiled module ---------------------------------------------------------------------

from ._core import (Equations, Model, __version__, comfort_reaction, format_version,  # noqa: E402
                    version_info)


def load(path, parameters: Optional[Dict[str, Any]] = None,
         inputs: Optional[Dict[str, Any]] = None) -> Model:
    """Reads and checks the model file ``path``.

    ``parameters`` overrides parameters and simulation settings as ``bgsim --set NAME=VALUE``
    does: name -> a number in SI units, or a text with a unit (``"16 [kN/m]"``).
    ``inputs`` defines or replaces signals as ``bgsim --input NAME=EXPRESSION`` does: name -> the
    right-hand side of an ``input`` statement (``"5 * step(t - 1) [N]"``, ``"iso8608(...)"``).
    Raises :class:`ModelError` with every error located.
    """
    return Model._load(_os.fspath(path), parameters, inputs)


def loads(text: str, name: str = "<string>", parameters: Optional[Dict[str, Any]] = None,
          inputs: Optional[Dict[str, Any]] = None) -> Model:
    """Reads and checks a model from ``text``; ``name`` names it in diagnostics (and includes are
    found beside it); ``parameters`` and ``inputs`` as for :func:`load`."""
    return Model._loads(text, name, parameters, inputs)
